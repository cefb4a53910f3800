"""The ros2 service's node in lock-step on a simulated clock, no ROS and no Zenoh: source → mapper → ros2 node →
a robot stand-in (a node on the ROS side's streams) → the ros2 node's `th/<hand>/state` → source. Every command
reaches the ROS side, every measured state comes back with the receipts of the commands before it, bad states are
rejected and counted, a robot that goes silent is flagged stale on the node's own clock."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from shared.models.hands import load_hand
from shared.models.hands.propose import propose, write_folder
from shared.nodes.base import Envelope, Rejections
from shared.nodes.lockstep import LockStep
from shared.nodes.mapper import MapperConfig, MapperNode
from shared.nodes.ros2_bridge import (
    STALE_REPEAT_NS,
    HandOutput,
    JointStateOut,
    Ros2BridgeConfig,
    Ros2Node,
    TransformsOut,
    default_command_topic,
    description_topic,
    ros_stream,
)
from shared.nodes.ros2_inputs import JointStateIn
from shared.nodes.source import SourceConfig, SourceNode
from shared.wire.messages import HandState, JointCommand

HAND = "allegro"
RATE_HZ = 200.0
MS = 1_000_000  # [ns]
STALE_AFTER_NS = 100 * MS
COMMANDS = ros_stream(default_command_topic(HAND))
STATES = ros_stream("/joint_states")
SHADOW_LEFT = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_left.urdf"


class RobotStandIn:
    """A robot on the ROS side: each command's positions come back `delay` rounds later through a first-order lag
    (`alpha` a round), stamped with the round's time; at the rounds in `bad` a JointState of a rejected class
    instead; silent from round `silent_from` on."""

    def __init__(self, delay: int, alpha: float, bad: dict[int, str], silent_from: int):
        self.kin = load_hand(HAND)
        self.delay, self.alpha, self.bad, self.silent_from = delay, alpha, bad, silent_from
        self.pending: deque[np.ndarray] = deque()
        self.q: np.ndarray | None = None
        self.rounds = 0
        self.sent: list[JointStateIn] = []  # the good ones

    subscribes = (COMMANDS,)

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> list[Envelope]:
        self.rounds += 1
        for envelope in inputs:
            self.pending.append(np.array(envelope.message.positions))
        if len(self.pending) <= self.delay or self.rounds >= self.silent_from:
            return []
        u = self.pending.popleft()
        self.q = u if self.q is None else self.q + self.alpha * (u - self.q)
        names, positions = self.kin.config.ros2.names, tuple(float(v) for v in self.q)
        kind = self.bad.get(self.rounds)
        if kind == "nonfinite":
            return [Envelope(STATES, JointStateIn(now_ns, names, (math.nan, *positions[1:])))]
        if kind == "unknown_joint":
            return [Envelope(STATES, JointStateIn(now_ns, ("no_such_joint", *names[1:]), positions))]
        if kind == "back_in_time":
            return [Envelope(STATES, JointStateIn(self.sent[-1].stamp_ns, names, positions))]
        msg = JointStateIn(now_ns, names, positions)
        self.sent.append(msg)
        return [Envelope(STATES, msg)]


def ros2_node(rejections: Rejections) -> Ros2Node:
    config = Ros2BridgeConfig(
        (HandOutput(HAND, period_ns=round(1e9 / RATE_HZ)),),
        robots=((HAND, "/joint_states"),),
        robot_stale_after_ns=STALE_AFTER_NS,
    )
    return Ros2Node(config, rejections)


def run(rounds: int, robot: RobotStandIn) -> tuple[list[dict], Ros2Node, Rejections]:
    rejections = Rejections()
    node = ros2_node(rejections)
    source = SourceNode(SourceConfig(scenario="tip_to_tip", rate_hz=RATE_HZ))
    mapper = MapperNode(MapperConfig(HAND, overrides={"mode": "joint"}))
    graph = LockStep({"source": source, "mapper": mapper, "ros2": node, "robot": robot}, RATE_HZ)
    return [graph.step() for _ in range(rounds)], node, rejections


def test_commands_go_out_states_come_back_bad_ones_are_counted_and_silence_is_flagged() -> None:
    bad = {60: "nonfinite", 61: "unknown_joint", 62: "back_in_time"}
    silent_from = 250
    robot = RobotStandIn(delay=3, alpha=0.5, bad=bad, silent_from=silent_from)
    rounds, node, rejections = run(400, robot)

    commands = [c for r in rounds for c in r.get(f"th/{HAND}/command", [])]
    sent = [o for r in rounds for o in r.get(COMMANDS, [])]
    assert len(commands) > 300 and not any(c.stale for c in commands)
    assert len(sent) == len(commands)  # each command on the ROS side, once, in order, as its JointState
    assert all(isinstance(o, JointStateOut) for o in sent)
    assert [list(o.positions) for o in sent] == [list(c.positions) for c in commands]  # allegro: canonical order
    assert [o.stamp_ns for o in sent] == [c.lineage.source_stamp_ns for c in commands]  # the PH frame's capture
    assert node.counters()[f"ros_commands_{HAND}"] == len(commands)
    (description,) = rounds[0][ros_stream(description_topic(HAND))]  # the URDF, on the first step
    assert "<robot" in description.urdf

    states: list[HandState] = [s for r in rounds for s in r.get(f"th/{HAND}/state", [])]
    measured = [s for s in states if not s.state_stale]
    assert rejections.counts == {"nonfinite": 1, "joint_names": 1, "timestamp": 1}  # never forwarded
    assert len(measured) == len(robot.sent)
    assert [s.measured_stamp_ns for s in measured] == [m.stamp_ns for m in robot.sent]
    assert all(np.allclose(s.positions, m.positions) for s, m in zip(measured, robot.sent, strict=True))
    assert all(s.measured_by == "ros2:/joint_states" for s in states)
    # Every command sent to the robot has its receipt in the next state (measured or stale), once; those after the
    # last state wait for the one after it.
    receipts = [r.command_seq for s in states for r in s.receipts]
    last_state_round = max(i for i, r in enumerate(rounds) if r.get(f"th/{HAND}/state"))
    waiting = sum(len(r.get(f"th/{HAND}/command", [])) for r in rounds[last_state_round + 1 :])
    assert receipts == [c.header.seq for c in commands][: len(commands) - waiting]

    # Silent from round `silent_from`: its last state, stamped at its round, reached the node a round later; stale
    # once more than the timeout has passed since (the next round), then again every STALE_REPEAT_NS.
    stale = [s for s in states if s.state_stale]
    round_ns = round(1e9 / RATE_HZ)
    received_ns = robot.sent[-1].stamp_ns + round_ns
    t_end_ns = 399 * round_ns
    first_ns = received_ns + STALE_AFTER_NS + round_ns
    assert stale[0].header.stamp_ns == first_ns
    assert len(stale) == (t_end_ns - first_ns) // STALE_REPEAT_NS + 1
    assert all(np.allclose(s.positions, robot.sent[-1].positions) for s in stale)
    assert node.robots[HAND].stale and node.counters()[f"robot_stale_states_{HAND}"] == len(stale)
    assert node.counters()[f"robot_states_{HAND}"] == len(measured)


def test_lockstep_is_deterministic() -> None:
    def once() -> list:
        rounds, _, _ = run(150, RobotStandIn(delay=2, alpha=0.3, bad={}, silent_from=10**9))
        return [(list(o.positions), o.stamp_ns) for r in rounds for o in r.get(COMMANDS, [])] + [
            list(s.positions) for r in rounds for s in r.get(f"th/{HAND}/state", [])
        ]

    assert once() == once()


def test_transforms_in_bytes_or_decoded_and_undecodable_ones_rejected() -> None:
    rejections = Rejections()
    node = ros2_node(rejections)
    tree = FrameTransforms()
    t = tree.transforms.add(parent_frame_id="world", child_frame_id="ph/wrist")
    t.timestamp.seconds, t.timestamp.nanos = 3, 5
    t.rotation.w = 1.0
    out = list(node.step([Envelope("ph/tf", tree.SerializeToString()), Envelope(f"th/{HAND}/tf", tree)], 10))
    records = [o.message for o in out if o.stream == ros_stream("/tf")]
    assert len(records) == 2 and all(isinstance(r, TransformsOut) for r in records)
    assert records[0].transforms[0].stamp_ns == 3_000_000_005 and records[0].transforms[0].child == "ph/wrist"
    assert list(node.step([Envelope("ph/tf", b"\xff\xff not a tree")], 20)) == []
    empty = FrameTransforms().SerializeToString()
    assert list(node.step([Envelope("ph/tf", empty), Envelope(f"th/{HAND}/command", b"\x01")], 30)) == []
    assert rejections.counts == {"undecodable": 2} and node.counters()["ros_tf_messages"] == 2
    assert JointCommand  # (the command's bytes above are no JointCommand: rejected as undecodable)


def test_both_sides_on_their_own_topics_each_hand_on_its_own(tmp_path: Path) -> None:
    """Both PHs and a hand per side in lock-step: each side's PH joints reach ROS on its own topic with that PH's
    joint names (the left's topic carries the side, as its name does), each hand's commands on its own topic; a
    frame of one side on the other's stream is rejected as `wrong_side`, never published."""
    left_hand = str(write_folder(propose(SHADOW_LEFT), tmp_path / "shadow_left"))
    left_name = load_hand(left_hand).name
    rejections = Rejections()
    node = Ros2Node(
        Ros2BridgeConfig(
            (HandOutput(HAND), HandOutput(left_hand)), tf=False, descriptions=False, sides=("left", "right")
        ),
        rejections,
    )
    assert {"ph/joints", "ph/left/joints"} <= set(node.subscribes)
    source = SourceNode(
        SourceConfig(scenario="right=tip_to_tip,left=open_close", rate_hz=RATE_HZ, sides=("left", "right"))
    )
    mode = {"mode": "distance"}
    right = MapperNode(MapperConfig(HAND, overrides=mode))
    left = MapperNode(MapperConfig(left_hand, "paradigmatic_left", overrides=mode, side="left"))
    graph = LockStep({"source": source, "mapper-right": right, "mapper-left": left, "ros2": node}, RATE_HZ)
    rounds = [graph.step() for _ in range(30)]

    def out(stream: str) -> list:
        return [m for r in rounds for m in r.get(stream, [])]

    for side, stream, topic, ph_hand in [
        ("right", "ph/joints", "/handmap/ph/joint_states", "paradigmatic"),
        ("left", "ph/left/joints", "/handmap/ph_left/joint_states", "paradigmatic_left"),
    ]:
        frames, published = out(stream), out(ros_stream(topic))
        assert len(frames) >= 25 and len(published) == len(frames), side  # the last round's frame: next round's
        assert all(p.names == load_hand(ph_hand).config.ros2.names for p in published)
        assert [list(p.positions) for p in published] == [list(f.positions) for f in frames[: len(published)]]
        assert [p.stamp_ns for p in published] == [f.header.stamp_ns for f in frames[: len(published)]]
    for hand in (HAND, left_name):
        commands, sent = out(f"th/{hand}/command"), out(ros_stream(default_command_topic(hand)))
        assert len(commands) >= 25 and [list(s.positions) for s in sent] == [
            list(c.positions) for c in commands[: len(sent)]
        ]
    assert not rejections.counts and node.counters()["ros_ph_joint_states_left"] == len(
        out(ros_stream("/handmap/ph_left/joint_states"))
    )

    # A left frame on the right's stream, and a side this node does not serve.
    (left_frame, *_) = out("ph/left/joints")
    assert node.bridge.on_ph_frame(left_frame, side="right") is None
    assert rejections.counts == {"wrong_side": 1}
    only_right = Ros2Node(Ros2BridgeConfig((HandOutput(HAND),), tf=False, descriptions=False), Rejections())
    assert only_right.bridge.on_ph_frame(left_frame) is None
    assert only_right.rejections.counts == {"wrong_side": 1}
