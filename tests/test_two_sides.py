"""Both of a person's hands at once, in process on a fake clock: the glove emulator plays each side its own
scenario on its own stream, each mapper takes its side's PH frames and refuses the other side's, grasp feedback
holds the PH its hand follows, and a replay routes each side's frames back to its stream."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.mapping import build_mapper
from shared.algorithms.mapping.mapper import MappingSession
from shared.core.errors import ParameterError
from shared.models.hands.propose import propose, write_folder
from shared.nodes.base import Envelope
from shared.nodes.lockstep import LockStep
from shared.nodes.mapper import MapperConfig, MapperNode
from shared.nodes.replay import ReplayNode
from shared.nodes.source import SourceConfig, SourceNode
from shared.wire.messages import Control, HandJoints, HandState, Stamper

SHADOW_LEFT = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_left.urdf"
MODE = {"mode": "distance"}  # (no workspace to build for a hand folder made here; the IK's phase still runs)
RIGHT, LEFT = "ph/joints", "ph/left/joints"


@pytest.fixture(scope="module")
def left_hand(tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(write_folder(propose(SHADOW_LEFT), tmp_path_factory.mktemp("hands") / "shadow_left"))


def both_sides(**config) -> SourceNode:
    return SourceNode(SourceConfig(sides=("left", "right"), rate_hz=100.0, **config))


def test_the_emulator_plays_each_side_its_scenario_on_its_stream() -> None:
    node = both_sides(scenario="right=tip_to_tip,left=open_close")
    out = [list(node.step((), 0)) for _ in range(3)]
    assert [[e.stream for e in tick] for tick in out] == [[RIGHT, LEFT]] * 3  # a frame a side a tick
    right, left = out[2][0].message, out[2][1].message
    assert (right.side, right.hand, right.scenario) == ("right", "paradigmatic", "tip_to_tip")
    assert (left.side, left.hand, left.scenario) == ("left", "paradigmatic_left", "open_close")
    one = SourceNode(SourceConfig(scenario="open_close", rate_hz=100.0))  # the left PH plays the right's joints
    for _ in range(3):
        same = one.tick()
    assert same is not None and list(left.positions) == list(same.positions)
    # One scenario for both sides; a START may name each side's.
    node.on_control(Control(action=Control.START, scenario="left=sphere"))
    assert {p.side: p.scenario for p in node.players.values()} == {"right": "tip_to_tip", "left": "sphere"}
    node.on_control(Control(action=Control.START, scenario="left=juggle"))
    assert node.rejections.counts == {"unknown_scenario": 1}
    with pytest.raises(ParameterError, match="unknown scenario 'juggle'"):
        SourceConfig(scenario="right=juggle")


def test_grasp_feedback_holds_the_ph_its_hand_follows(left_hand: str) -> None:
    """A left hand's touch of the sphere stops the left PH's finger; the right PH's goes on."""
    node = both_sides(scenario="sphere", hand_sides={"allegro": "right"})
    for _ in range(5):
        node.tick_sides()
    state = HandState(hand=left_hand)
    state.fingers.add(finger="index", touching=["sphere"])
    assert node.on_state(state) == ["index"]
    assert set(node.players["left"].hold.held) == {"index"} and not node.players["right"].hold.held


def test_the_mappers_take_their_sides_frames_in_a_lockstep(left_hand: str) -> None:
    """Source (both sides) + a right and a left mapper: each maps exactly its side's frames, as a mapper of that
    pair alone maps them."""
    source = both_sides(scenario="right=tip_to_tip,left=open_close")
    right = MapperNode(MapperConfig("allegro", overrides=MODE))
    left = MapperNode(MapperConfig(left_hand, "paradigmatic_left", overrides=MODE, side="left"))
    assert right.subscribes[0] == RIGHT and left.subscribes[0] == LEFT
    graph = LockStep({"source": source, "mapper-allegro": right, "mapper-shadow_left": left}, 100.0)
    frames: dict[str, list[HandJoints]] = {RIGHT: [], LEFT: []}
    commands: dict[str, list[list[float]]] = {"allegro": [], "shadow_left": []}
    for _ in range(40):
        out = graph.step()
        for stream in frames:
            frames[stream] += out.get(stream, [])
        for hand in commands:
            commands[hand] += [list(c.positions) for c in out.get(f"th/{hand}/command", [])]
    assert len(commands["allegro"]) == len(commands["shadow_left"]) == 40
    assert not right.rejections.counts and not left.rejections.counts
    for primary, hand, stream in [("paradigmatic", "allegro", RIGHT), ("paradigmatic_left", left_hand, LEFT)]:
        alone = MappingSession(build_mapper(primary, hand, MODE))
        expected = [alone.step(np.array(f.positions), f.header.stamp_ns).q.tolist() for f in frames[stream]]
        name = "allegro" if hand == "allegro" else "shadow_left"
        np.testing.assert_allclose(commands[name], expected, atol=0, rtol=0)
    # The two sides played different motions: the left hand's commands are not the right PH's motion mirrored.
    assert frames[LEFT][-1].positions != frames[RIGHT][-1].positions


def test_a_frame_of_the_other_side_or_ph_is_rejected_and_counted(left_hand: str) -> None:
    node = MapperNode(MapperConfig(left_hand, "paradigmatic_left", overrides={"mode": "joint"}, side="left"))
    stamper = Stamper("glove")
    zeros = [0.0] * node.session.mapper.primary.nq
    wrong = [
        HandJoints(hand="paradigmatic_left", positions=zeros, side="right"),  # the other side's, on the left key
        HandJoints(hand="paradigmatic", positions=zeros, side="left"),  # the right PH model
        HandJoints(hand="paradigmatic_left", positions=zeros),  # no side: a right frame from before two sides
    ]
    for frame in wrong:
        stamper.stamp(frame, 0)
    assert list(node.step([Envelope(LEFT, f) for f in wrong], 0)) == []
    assert node.rejections.counts == {"wrong_side": 2, "unknown_hand": 1}
    good = HandJoints(hand="paradigmatic_left", positions=zeros, side="left")
    stamper.stamp(good, 1)
    assert [e.stream for e in node.step([Envelope(LEFT, good)], 1)] == [
        "th/shadow_left/command",
        "th/shadow_left/mapping",
    ]
    # A right PH's frames are never a left side's.
    with pytest.raises(ParameterError, match="'paradigmatic' is a right hand"):
        MapperNode(MapperConfig(left_hand, "paradigmatic", overrides={"mode": "joint"}, side="left"))


def test_a_replay_routes_each_sides_frames_to_its_stream() -> None:
    source = both_sides()
    stamper = {RIGHT: Stamper("source"), LEFT: Stamper("source-left")}
    recorded = []
    for i in range(4):
        for stream, frame in source.tick_sides():
            stamper[stream].stamp(frame, i * 10_000_000)
            recorded.append(frame)
    old = HandJoints(hand="paradigmatic", positions=recorded[0].positions)  # a frame from before: no side
    old.header.stamp_ns = 45_000_000
    node = ReplayNode([*recorded, old])
    out = [*node.step((), 0), *node.step((), 10**9)]  # (the first step starts the replay's clock)
    assert [e.stream for e in out] == [RIGHT, LEFT] * 4 + [RIGHT]
    assert all(e.message.side == ("left" if e.stream == LEFT else "right") for e in out[:-1])
