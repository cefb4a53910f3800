"""The services' nodes in process, on a fake clock: input checks, the stale-input hold, the velocity limit, the
simulator's phase lock and state, grasp feedback, and the lock-step graph — no transport, no sleep, no wall clock.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.core.errors import ParameterError
from shared.models.hands import load_hand
from shared.models.human.motions import open_pose
from shared.nodes.figures.contacts import object_touches
from shared.nodes.grasp import GRASP_RULES, GraspHold, GraspRule
from shared.nodes.lockstep import LockStep
from shared.nodes.mapper import BACKLOG_AGE_NS, STALE_REPEAT_NS, MapperConfig, MapperNode
from shared.nodes.sim import SimConfig, SimNode
from shared.nodes.source import SourceConfig, SourceNode
from shared.wire.messages import Control, HandJoints, HandState, JointCommand, Stamper

HAND = "allegro"
MS = 1_000_000  # [ns]
T0 = 1_800_000_000_000_000_000  # [ns] the fake clock's start: a wall-clock-like time, so stamps pass the age check


@pytest.fixture(scope="module")
def primary():
    return load_hand("paradigmatic")


class Glove:
    """Stamped PH frames on the fake clock."""

    def __init__(self, primary):
        self.primary, self.stamper = primary, Stamper("glove")

    def frame(self, now_ns: int, q: np.ndarray | None = None) -> HandJoints:
        q = open_pose(self.primary) if q is None else q
        frame = HandJoints(hand="paradigmatic", positions=np.asarray(q).tolist())
        self.stamper.stamp(frame, now_ns)
        return frame


@pytest.fixture
def mapper() -> MapperNode:
    return MapperNode(MapperConfig(HAND, overrides={"mode": "joint"}))


# --- mapper ---------------------------------------------------------------------------------------------------


def test_a_good_frame_gives_a_command_within_limits_with_its_lineage(mapper, primary) -> None:
    glove = Glove(primary)
    frame = glove.frame(T0)
    command = mapper.on_frame(frame, T0 + 100_000)
    assert command is not None and command.hand == HAND and not command.stale
    q = np.array(command.positions)
    assert q.shape == (mapper.hand.nq,) and np.all(q >= mapper.hand.lower) and np.all(q <= mapper.hand.upper)
    assert command.lineage.source_seq == frame.header.seq and command.lineage.source_stamp_ns == T0
    assert command.lineage.mapper_received_ns == T0 + 100_000
    info = mapper.mapping_info()
    assert info.mode == "joint" and [f.finger for f in info.fingers] == list(mapper.hand.fingers)
    assert info.lineage == command.lineage


@pytest.mark.parametrize(
    ("reason", "change"),
    [
        ("nonfinite", lambda f: f.positions.__setitem__(0, float("nan"))),
        ("joint_count", lambda f: f.positions.pop()),
        ("unknown_hand", lambda f: setattr(f, "hand", "no_such_hand")),
        ("out_of_range", lambda f: f.positions.__setitem__(3, 10.0)),
        ("timestamp", lambda f: setattr(f.header, "stamp_ns", T0 + 20_000 * MS)),
    ],
)
def test_bad_frames_are_counted_by_reason_and_give_no_command(mapper, primary, reason: str, change) -> None:
    frame = Glove(primary).frame(T0)
    change(frame)
    assert mapper.on_frame(frame, T0) is None
    assert mapper.rejections.counts == {reason: 1}


def test_a_frame_out_of_sequence_is_rejected(mapper, primary) -> None:
    glove = Glove(primary)
    for i in range(3):
        assert mapper.on_frame(glove.frame(T0 + i * MS), T0 + i * MS) is not None
    old = glove.frame(T0 + 3 * MS)
    old.header.seq = 2
    assert mapper.on_frame(old, T0 + 3 * MS) is None
    assert mapper.rejections.counts == {"sequence": 1}


def test_stale_input_holds_the_last_command_repeated_then_resumes(mapper, primary) -> None:
    glove = Glove(primary)
    last = mapper.on_frame(glove.frame(T0), T0)
    assert mapper.poll(T0 + 49 * MS) is None  # not yet stale (50 ms)
    held = mapper.poll(T0 + 50 * MS)
    assert held is not None and held.stale and list(held.positions) == list(last.positions)
    assert mapper.stale and mapper.stale_holds == 1
    assert mapper.poll(T0 + 50 * MS + STALE_REPEAT_NS - 1) is None  # repeated every 100 ms, not more often
    assert mapper.poll(T0 + 50 * MS + STALE_REPEAT_NS).stale
    resumed = mapper.on_frame(glove.frame(T0 + 300 * MS), T0 + 300 * MS)
    assert resumed is not None and not resumed.stale and not mapper.stale
    assert mapper.poll(T0 + 301 * MS) is None


def test_no_command_is_held_before_the_first_frame(mapper) -> None:
    assert mapper.poll(T0 + 10_000 * MS) is None


def test_the_command_moves_no_joint_faster_than_the_velocity_limit(primary) -> None:
    node = MapperNode(MapperConfig(HAND, overrides={"mode": "joint", "max_joint_velocity": 2.0}))
    glove = Glove(primary)
    q_open = open_pose(primary)
    q_closed = primary.clamp(q_open + 1.0)  # every joint jumps by up to 1 rad in one frame
    first = np.array(node.on_frame(glove.frame(T0, q_open), T0).positions)
    second = np.array(node.on_frame(glove.frame(T0 + 10 * MS, q_closed), T0 + 10 * MS).positions)
    step = np.abs(second - first).max()
    assert 0 < step <= 2.0 * 0.010 + 1e-12  # 2 rad/s over the frames' 10 ms


def test_parameters_change_between_frames_and_bad_ones_are_rejected(mapper, primary) -> None:
    glove = Glove(primary)
    mapper.on_control(Control(action=Control.SET_PARAMETERS, mode="distance"))
    mapper.on_frame(glove.frame(T0), T0)
    assert mapper.mapping_info().mode == "distance"
    mapper.on_control(Control(action=Control.SET_PARAMETERS, parameters_json='{"r_in": -1}'))
    assert mapper.on_frame(glove.frame(T0 + MS), T0 + MS) is not None  # the old parameters map on
    assert mapper.rejections.counts == {"parameters": 1} and mapper.mapping_info().mode == "distance"


def test_new_parameters_go_on_from_the_last_command_velocity_limited(primary) -> None:
    """A mode switch is no jump: the first command of the new mapping is within the velocity limit's box of the
    last command of the old one."""
    node = MapperNode(MapperConfig(HAND, overrides={"mode": "joint"}))
    glove = Glove(primary)
    q_closed = primary.clamp(open_pose(primary) + 1.0)
    last = None
    for i in range(100):  # 0.5 s at 200 Hz: the joint map has arrived
        last = node.on_frame(glove.frame(T0 + 5 * i * MS, q_closed), T0 + 5 * i * MS)
    assert last is not None
    node.on_control(Control(action=Control.SET_PARAMETERS, parameters_json='{"max_joint_velocity": 2.0}'))
    fresh = np.array(node.on_frame(glove.frame(T0 + 500 * MS, open_pose(primary)), T0 + 500 * MS).positions)
    assert node.mapping_info().parameters_json != "" and node.session.mapper.params.max_joint_velocity == 2.0
    step = np.abs(fresh - np.array(last.positions)).max()
    assert 0 < step <= 2.0 * 0.005 + 1e-12  # 2 rad/s over the frames' 5 ms


def test_a_control_for_another_hand_changes_nothing(mapper, primary) -> None:
    mapper.on_control(Control(action=Control.SET_PARAMETERS, hand="dlr_hit2", mode="distance"))
    mapper.on_frame(Glove(primary).frame(T0), T0)
    assert mapper.mapping_info().mode == "joint"


# --- simulator ------------------------------------------------------------------------------------------------


@pytest.fixture
def sim():
    node = SimNode(SimConfig(HAND, physics_rate_hz=1000.0, state_rate_hz=100.0))
    yield node
    node.close()


def command_for(node: SimNode, q: np.ndarray, seq: int, now_ns: int, stale: bool = False) -> JointCommand:
    command = JointCommand(hand=node.hand.name, positions=np.asarray(q).tolist(), stale=stale)
    command.header.seq, command.header.stamp_ns, command.header.publisher = seq, now_ns, "mapper"
    command.lineage.source_stamp_ns = now_ns - 500_000
    return command


def test_state_every_tenth_tick_with_a_receipt_per_fresh_command(sim) -> None:
    q = (sim.hand.lower + sim.hand.upper) / 2
    outputs = []
    for i in range(20):
        now = T0 + i * MS
        if i % 2 == 0:
            assert sim.on_command(command_for(sim, q, i // 2 + 1, now), now)
        outputs.append(sim.tick(now))
    states = [o.state for o in outputs if o is not None]
    assert [o is not None for o in outputs] == [i % 10 == 9 for i in range(20)]
    assert [len(s.receipts) for s in states] == [5, 5] and states[-1].physics_steps == 20
    assert [f.finger for f in states[0].fingers] == list(sim.hand.fingers)
    assert len(states[0].positions) == sim.hand.nq and not states[0].command_stale


@pytest.mark.parametrize(
    ("reason", "change"),
    [
        ("unknown_hand", lambda c: setattr(c, "hand", "dlr_hit2")),
        ("joint_count", lambda c: c.positions.pop()),
        ("nonfinite", lambda c: c.positions.__setitem__(0, float("inf"))),
        ("out_of_limits", lambda c: c.positions.__setitem__(0, 99.0)),
    ],
)
def test_bad_commands_never_reach_the_hand(sim, reason: str, change) -> None:
    command = command_for(sim, (sim.hand.lower + sim.hand.upper) / 2, 1, T0)
    change(command)
    assert not sim.on_command(command, T0)
    assert sim.rejections.counts == {reason: 1}
    assert sim.inbox.take()[0] is None


def test_commands_that_stop_or_are_held_upstream_report_stale(sim) -> None:
    q = (sim.hand.lower + sim.hand.upper) / 2
    sim.on_command(command_for(sim, q, 1, T0), T0)
    states = [sim.tick(T0 + i * MS) for i in range(10)]
    assert not states[-1].state.command_stale
    states = [sim.tick(T0 + (10 + i) * MS) for i in range(50)]  # 60 ms without a command
    assert states[-1].state.command_stale
    sim.on_command(command_for(sim, q, 2, T0 + 60 * MS), T0 + 60 * MS)
    assert not [sim.tick(T0 + (60 + i) * MS) for i in range(10)][-1].state.command_stale
    sim.on_command(command_for(sim, q, 3, T0 + 70 * MS, stale=True), T0 + 70 * MS)  # the mapper's held command
    last = [sim.tick(T0 + (70 + i) * MS) for i in range(10)][-1].state
    assert last.command_stale and not last.receipts  # a held command is no new frame: no receipt


def test_a_hand_commanded_at_250_hz_steps_four_physics_steps_a_tick_to_the_same_motion() -> None:
    """With its commands' rate known, the simulator wakes once per command period: 4 steps a tick at 250 Hz, the
    states still every 10 ms of physics on average, and the hand where ticking every step leaves it."""
    config = SimConfig(HAND, physics_rate_hz=1000.0, state_rate_hz=100.0, command_rate_hz=250.0)
    assert (config.steps_per_tick, config.tick_rate_hz) == (4, 250.0)
    assert SimConfig(HAND, command_rate_hz=30.0).steps_per_tick == 10  # at most a state period a tick
    assert SimConfig(HAND, command_rate_hz=300.0).steps_per_tick == 3  # a command at the first tick after it
    per_step, per_command = SimNode(SimConfig(HAND)), SimNode(config)
    assert per_command.schedule.period_ns == 4 * MS
    q0 = per_step.hand.neutral()
    q1 = q0 + 0.6 * (per_step.hand.upper - q0)
    states = {id(per_step): [], id(per_command): []}
    for node, step_ms in ((per_step, 1), (per_command, 4)):
        for t_ms in range(0, 200, step_ms):
            now = T0 + t_ms * MS
            if t_ms % 4 == 0:  # a command every 4 ms, arrived by the tick at its time
                q = q0 + (q1 - q0) * min(1.0, t_ms / 100)
                assert node.on_command(command_for(node, q, t_ms // 4 + 1, now), now)
            output = node.tick(now)
            if output is not None:
                states[id(node)].append(output.state)
    slow, fast = states[id(per_step)], states[id(per_command)]
    assert [s.physics_steps for s in slow] == list(range(10, 201, 10))
    assert [s.physics_steps for s in fast] == [40 * k + b for k in range(5) for b in (12, 20, 32, 40)]
    assert sum(len(s.receipts) for s in fast) == sum(len(s.receipts) for s in slow) == 50
    np.testing.assert_array_equal(per_command.sim.joint_positions(), per_step.sim.joint_positions())
    assert np.abs(per_step.sim.joint_positions() - q0).max() > 0.3  # the hand moved
    per_step.close()
    per_command.close()


def test_the_ticks_lock_on_to_just_after_the_commands(sim) -> None:
    """Commands arriving 400 µs after each tick: the schedule moves until they arrive 150 µs before one."""
    schedule = sim.schedule
    q = (sim.hand.lower + sim.hand.upper) / 2
    schedule.restart(T0)
    arrival, seq = T0 + 400_000, 1  # a fixed phase in absolute time; the ticks move towards it
    for i in range(3000):
        schedule.tick = i
        due = schedule.due_ns
        while arrival <= due:  # what has arrived by this tick
            sim.on_command(command_for(sim, q, seq, arrival), arrival)
            arrival, seq = arrival + MS, seq + 1
        sim.tick(due)
    lead = (schedule.start_ns - arrival) % MS
    assert abs(lead - 150_000) < 20_000, lead
    assert sim.phase_report().startswith("commands arrived")


def test_a_start_of_another_scenario_places_its_object(sim) -> None:
    assert not sim.sim.object_names
    sim.on_control(Control(action=Control.START, scenario="sphere"))
    sim.tick(T0)
    assert list(sim.sim.object_names.values()) == ["sphere"]


# --- source and grasp feedback --------------------------------------------------------------------------------


def test_a_paused_source_publishes_nothing_until_started() -> None:
    node = SourceNode(SourceConfig(paused=True, rate_hz=100.0))
    assert node.tick() is None
    node.on_control(Control(action=Control.START, scenario="open_close"))
    frames = [node.tick() for _ in range(3)]
    assert [f.scenario_time_s for f in frames] == [0.0, 0.01, 0.02]
    assert {f.scenario for f in frames} == {"open_close"}
    node.on_control(Control(action=Control.STOP))
    assert node.tick() is None


def test_a_start_of_an_unknown_scenario_is_rejected() -> None:
    node = SourceNode(SourceConfig(paused=True))
    node.on_control(Control(action=Control.START, scenario="juggle"))
    assert node.rejections.counts == {"unknown_scenario": 1} and node.tick() is None


@pytest.mark.parametrize(
    "config",
    [{"rate_hz": 0.0}, {"rate_hz": 5000.0}, {"scenario": "juggle"}, {"noise_rad": -0.1}],
)
def test_a_bad_source_config_names_the_field(config: dict) -> None:
    with pytest.raises(ParameterError, match=next(iter(config)).split("_")[0]):
        SourceConfig(**config)


def touching_state(hand: str, fingers: dict[str, list[str]]) -> HandState:
    state = HandState(hand=hand)
    for finger, touching in fingers.items():
        state.fingers.add(finger=finger, touching=touching)
    return state


def test_a_finger_touching_the_object_stops_its_primary_finger(primary) -> None:
    node = SourceNode(SourceConfig(scenario="sphere", rate_hz=100.0))
    node.tick()
    before = np.array(node.tick().positions)
    target = load_hand(HAND).config
    touching = touching_state(HAND, {"index": ["sphere"], "middle": ["ring"], "ring": ["middle"]})
    assert object_touches(touching, target) == {"index"}  # fingers touching each other do not count
    assert node.on_state(touching) == ["index"]
    idx = primary.finger_joint_index["index"]
    later = [np.array(node.tick().positions) for _ in range(50)]
    assert all(np.array_equal(q[idx], before[idx]) for q in later)  # held where it was
    other = primary.finger_joint_index["little"]
    assert not np.array_equal(later[-1][other], before[other])  # the others close on
    node.on_control(Control(action=Control.START))  # a restart releases every finger
    assert not node.hold.held


def test_feedback_applies_only_in_scenarios_with_an_object() -> None:
    node = SourceNode(SourceConfig(scenario="tip_to_tip"))
    node.tick()
    assert node.on_state(touching_state(HAND, {"index": ["sphere"]})) == []
    node.on_control(Control(action=Control.START, scenario="sphere"))
    node.tick()
    assert node.on_state(touching_state(HAND, {"index": ["sphere"]})) == ["index"]


def test_a_state_of_an_unknown_hand_holds_nothing() -> None:
    node = SourceNode(SourceConfig(scenario="sphere"))
    node.tick()
    assert node.on_state(touching_state("no_such_hand", {"index": ["sphere"]})) == []


def test_grasp_hold_keeps_only_its_stopping_fingers(primary) -> None:
    hold = GraspHold(primary, GraspRule(stopping=("thumb", "index")))
    q = open_pose(primary)
    assert hold.update(["index", "middle"], q) == ["index"]
    assert hold.update(["index"], q) == []  # a stopped finger stays stopped, at its first values
    moved = hold.apply(q + 0.1)
    idx = primary.finger_joint_index["index"]
    assert np.array_equal(moved[idx], q[idx]) and not np.array_equal(moved, q)


def play(node: SourceNode) -> np.ndarray:
    """Every frame a started source plays until it is done, (frames, nq) [rad]."""
    frames = []
    while (frame := node.tick()) is not None:
        frames.append(frame.positions)
    assert node.done
    return np.array(frames)


def largest_step_bound(node: SourceNode, own: np.ndarray) -> float:
    """[rad] the largest joint step a smooth repeat may take in one frame: the larger of the motion's own largest
    step (`own`, one play of it) and the way back's, whose eased speed peaks at π/2 × its distance / its duration."""
    motion, rate = node.motion, node.config.rate_hz
    distance = float(np.max(np.abs(motion(motion.duration) - motion(0.0))))
    back = np.pi / 2 * distance / node.back_s / rate if node.back_s else 0.0
    return 1.01 * max(float(np.max(np.abs(np.diff(own, axis=0)))), back)


def test_a_scenario_plays_its_length_once_and_ends() -> None:
    """`play_s` = the motion's length: exactly length × rate frames, the last one the motion's end, then nothing
    (done) until the next start, which plays it again."""
    rate = 100.0
    length = SourceNode(SourceConfig(scenario="tip_to_tip")).motion.duration
    node = SourceNode(SourceConfig(scenario="tip_to_tip", rate_hz=rate, play_s=length))
    frames = play(node)
    assert len(frames) == round(length * rate) == 1400
    assert np.allclose(frames[-1], node.motion(length - 1 / rate)) and node.repeats == pytest.approx(1.0)
    assert node.tick() is None
    node.on_control(Control(action=Control.START))
    assert not node.done and len(play(node)) == 1400


@pytest.mark.parametrize("scenario", ["sphere", "random", "tip_to_tip"])
def test_a_repeated_scenario_goes_back_to_its_start_smoothly(scenario: str) -> None:
    """Past its end a motion repeats; one that ends away from its start (the sphere closed, random anywhere) goes
    back to it eased, so no frame steps further than the motion's own moves or the way back's peak speed allow
    (today's repeat of the sphere jumped 1.3 rad in one frame)."""
    rate = 100.0
    once = SourceNode(SourceConfig(scenario=scenario, rate_hz=rate))
    length = once.motion.duration
    own = np.array([once.motion(k / rate) for k in range(round(length * rate) + 1)])
    play_s = length + 1.5 * (length + once.back_s)  # once, then one and a half more, each with its way back
    node = SourceNode(SourceConfig(scenario=scenario, rate_hz=rate, play_s=play_s))
    frames = play(node)
    assert len(frames) == round(play_s * rate)
    assert node.repeats == pytest.approx(2.5)
    assert node.back_s == (0.0 if scenario == "tip_to_tip" else 1.5)
    steps = np.max(np.abs(np.diff(frames, axis=0)), axis=1)
    assert steps.max() <= largest_step_bound(once, own), (steps.argmax(), steps.max())
    cycle = round((length + node.back_s) * rate)
    assert np.allclose(frames[cycle], frames[0])  # each repetition starts where the first did


def test_the_way_back_starts_where_the_grasp_held_the_hand(primary) -> None:
    """A finger stopped on the sphere stays until the motion's end, then the whole hand goes back to open from
    where it is (no jump to the motion's closed pose), lets go of the object, and feedback waits for the next
    closing."""
    rate = 100.0
    node = SourceNode(SourceConfig(scenario="sphere", rate_hz=rate, play_s=12.0))
    for _ in range(100):
        node.tick()
    assert node.on_state(touching_state(HAND, {"index": ["sphere"]})) == ["index"]
    frames = play(node)
    idx = primary.finger_joint_index["index"]
    closing = round(node.motion.duration * rate) - 100  # frames left of the first closing
    assert np.allclose(frames[: closing - 1, idx], frames[0, idx])  # held until the end of the closing
    steps = np.max(np.abs(np.diff(frames, axis=0)), axis=1)
    own = np.array([node.motion(k / rate) for k in range(round(node.motion.duration * rate) + 1)])
    assert steps.max() <= largest_step_bound(node, own)
    assert not node.hold.held  # let go on the way back


# --- lock-step ------------------------------------------------------------------------------------------------


def test_lockstep_closes_the_loop_and_is_deterministic() -> None:
    def run() -> list[tuple[list[float], list[str]]]:
        source = SourceNode(SourceConfig(scenario="sphere", rate_hz=200.0, once=True))
        mapper = MapperNode(MapperConfig(HAND, overrides={"mode": "joint"}))
        sim = SimNode(
            SimConfig(
                HAND,
                physics_rate_hz=400.0,
                state_rate_hz=200.0,
                scenario="sphere",
                phase_lead_ns=None,
                command_rate_hz=200.0,
            )
        )
        graph, out = LockStep({"source": source, "mapper": mapper, "sim": sim}, 200.0), []
        try:
            for _ in range(800):
                (command,) = graph.step()[f"th/{HAND}/command"]
                out.append((list(command.positions), sorted(source.hold.held)))
        finally:
            sim.close()
        return out

    first, second = run(), run()
    assert first == second
    assert first[-1][1], "no finger ever stopped on the sphere"


def test_a_second_source_is_reported_and_counted(mapper, primary) -> None:
    glove, other = Glove(primary), Glove(primary)
    other.stamper.publisher = "source-of-another-graph"
    assert mapper.on_frame(glove.frame(T0), T0) is not None
    assert mapper.on_frame(glove.frame(T0 + MS), T0 + MS) is not None
    assert mapper.other_publishers == 0
    mapper.on_frame(other.frame(T0 + 2 * MS), T0 + 2 * MS)
    mapper.on_frame(other.frame(T0 + 3 * MS), T0 + 3 * MS)
    assert mapper.other_publishers == 1  # once per publisher that joins, not per frame


def test_a_second_mapper_is_reported_and_counted(sim) -> None:
    q = (sim.hand.lower + sim.hand.upper) / 2
    sim.on_command(command_for(sim, q, 1, T0), T0)
    second = command_for(sim, q, 1, T0 + MS)
    second.header.publisher = "mapper-of-another-graph"
    sim.on_command(second, T0 + MS)
    assert sim.inbox.other_publishers == 1


def test_the_pinch_stops_thumb_and_index_together_once_both_touch(primary) -> None:
    hold = GraspHold(primary, GRASP_RULES["cylinder"])
    q = open_pose(primary)
    assert hold.update(["thumb"], q) == []  # the thumb alone on the rod: it keeps closing
    assert not hold.held
    later = q + 0.05
    assert sorted(hold.update(["thumb", "index", "middle"], later)) == ["index", "thumb"]
    thumb = primary.finger_joint_index["thumb"]
    assert np.array_equal(hold.apply(q)[thumb], later[thumb])


def test_tip_to_tip_has_no_grasp_feedback() -> None:
    node = SourceNode(SourceConfig(scenario="tip_to_tip"))
    assert node.hold is None


def test_a_frame_waiting_behind_a_newer_one_is_outdated_after_two_frame_periods() -> None:
    """The mapper service maps a backlog frame by frame, but not a frame that has waited longer than two of the
    frames' periods (at least BACKLOG_AGE_NS): a standing queue would add its wait to every command."""
    node = MapperNode(MapperConfig("allegro", overrides={"mode": "joint"}))
    stamper = Stamper("glove")
    q = open_pose(node.session.mapper.primary).tolist()
    t0 = 1_000_000_000_000
    period = 4_000_000  # 250 Hz: two periods are more than BACKLOG_AGE_NS
    for k in range(20):
        frame = HandJoints(hand="paradigmatic", positions=q)
        stamper.stamp(frame, t0 + k * period)
        assert node.on_frame(frame, frame.header.stamp_ns + 100_000) is not None
    assert node.frame_period_ns == pytest.approx(period)
    waiting = HandJoints(hand="paradigmatic", positions=q)
    stamper.stamp(waiting, t0 + 20 * period)
    stamp = waiting.header.stamp_ns
    assert not node.outdated(waiting, stamp + 2 * period)
    assert node.outdated(waiting, stamp + 2 * period + 1)
    fresh = MapperNode(MapperConfig("allegro", overrides={"mode": "joint"}))  # no period measured yet
    assert not fresh.outdated(waiting, stamp + BACKLOG_AGE_NS)
    assert fresh.outdated(waiting, stamp + BACKLOG_AGE_NS + 1)


def test_object_contacts_say_which_fingers_touched_and_together() -> None:
    """The `object_contacts` block from simulator states: per finger the states on the object and the first one's
    time, and the most fingers on it in one state; fingers touching each other are no object."""
    from shared.nodes.figures.contacts import ObjectContacts

    contacts = ObjectContacts(load_hand)
    for t, fingers in [
        (10.0, {"index": ["thumb"], "thumb": ["index"]}),
        (10.5, {"index": ["sphere"]}),
        (11.0, {"index": ["sphere"], "thumb": ["sphere"], "middle": ["sphere"]}),
        (11.5, {"thumb": ["sphere"]}),
    ]:
        state = touching_state(HAND, fingers)
        state.sim_time_s = t
        contacts.add(state)
    figures = contacts.figures()[HAND]
    assert figures["states"] == 4
    assert figures["fingers"] == {
        "thumb": {"states": 2, "first_s": 1.0},
        "index": {"states": 2, "first_s": 0.5},
        "middle": {"states": 1, "first_s": 1.0},
    }
    assert figures["most_at_once"] == ["thumb", "index", "middle"]
