"""A robot's state in, through the ros2 service: `handmap run --robot ros2` closes the loop with a robot stand-in
(tests/ros2_robot_standin.py, a real rclpy node), and the robot node's checks, staleness and figures in process."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.figures.tracking import tracking_figures
from shared.core.errors import MessageError
from shared.models.hands import load_hand
from shared.nodes.base import Rejections
from shared.nodes.ros2_inputs import JointStateCheck, JointStateIn, PhJointsInput, RobotStateNode
from shared.wire.messages import JointCommand
from shared.wire.recording.reader import iter_recorded
from tests.support import GIVE_UP_S, ROOT, JsonLinesProcess, graph_settings, handmap
from tests.test_ros2_graph import ros_environment

MS = 1_000_000  # [ns]


def joint_state(kin, q, stamp_ns: int, names=None) -> JointStateIn:
    """`q` (canonical order) as a driver's JointState, in the hand's ROS order."""
    ros2 = kin.config.ros2
    return JointStateIn(stamp_ns, tuple(names or ros2.names), tuple(float(q[i]) for i in ros2.order))


def test_joint_state_check_reorders_and_rejects_each_bad_class() -> None:
    kin = load_hand("allegro")
    check = JointStateCheck(kin)
    q = kin.mid_range()
    shuffled = JointStateIn(
        10, tuple(reversed(kin.config.ros2.names)), tuple(reversed([q[i] for i in kin.config.ros2.order]))
    )
    assert np.array_equal(check.check(shuffled), q)  # any order of names, put in canonical order
    good = joint_state(kin, q, 20)
    names = list(good.names)
    bad = {
        "joint_names": JointStateIn(30, (*names[:-1], "arm_elbow"), good.positions),
        "joint_count": JointStateIn(30, good.names, good.positions[:-1]),
        "nonfinite": JointStateIn(30, good.names, (math.inf, *good.positions[1:])),
        "timestamp": JointStateIn(10, good.names, good.positions),  # before the last accepted (10)
    }
    missing = JointStateIn(30, good.names[:-1], good.positions[:-1])
    for reason, msg in [*bad.items(), ("joint_count", missing)]:
        with pytest.raises(MessageError) as error:
            check.check(msg)
        assert error.value.reason == reason, (reason, str(error.value))
    assert np.array_equal(check.check(good), q)


def test_robot_state_node_fills_the_state_flags_a_silent_robot_and_carries_receipts() -> None:
    kin = load_hand("allegro")
    rejections = Rejections()
    node = RobotStateNode("allegro", 100 * MS, "/joint_states", rejections)
    q = kin.mid_range()
    command = JointCommand(hand="allegro", positions=q.tolist())
    command.header.seq, command.header.stamp_ns, command.lineage.source_stamp_ns = 7, 1000, 900
    node.on_command(command, 1500)
    state = node.on_joint_state(joint_state(kin, q, 2000), now_ns=2500)
    assert state is not None and not state.state_stale
    assert state.measured_by == "ros2:/joint_states" and state.measured_stamp_ns == 2000
    assert np.allclose(state.positions, q)
    tips = np.array([[f.tip_position.x, f.tip_position.y, f.tip_position.z] for f in state.fingers])
    assert np.allclose(tips, kin.tip_positions(q))  # forward kinematics of the measured joints
    (receipt,) = state.receipts
    assert (receipt.command_seq, receipt.received_ns, receipt.lineage.source_stamp_ns) == (7, 1500, 900)
    assert node.on_joint_state(joint_state(kin, q, 1999), now_ns=2600) is None  # back in time
    assert rejections.counts == {"timestamp": 1}
    assert node.tick(2500 + 100 * MS) is None  # not yet stale
    stale = node.tick(2501 + 100 * MS)
    assert stale is not None and stale.state_stale and not stale.receipts and np.allclose(stale.positions, q)
    back = node.on_joint_state(joint_state(kin, q, 3000), now_ns=3000 + 100 * MS)
    assert back is not None and not back.state_stale and not node.stale


def test_ph_joints_from_ros_are_canonical_frames_stamped_at_capture() -> None:
    ph = PhJointsInput("paradigmatic")
    kin = ph.kin
    q = kin.mid_range()
    frame = ph.on_joint_state(joint_state(kin, q, 5000))
    assert frame is not None and frame.hand == "paradigmatic" and np.allclose(frame.positions, q)
    assert list(frame.joint_names) == list(kin.joint_names) and frame.lineage.source_stamp_ns == 5000
    assert ph.on_joint_state(joint_state(kin, q, 4000)) is None and ph.rejections.counts == {"timestamp": 1}


def first_order(t_s: np.ndarray, u: np.ndarray, tau_s: float) -> np.ndarray:
    y = np.empty_like(u)
    y[0] = u[0]
    for k in range(1, len(u)):
        y[k] = y[k - 1] + (1 - math.exp(-(t_s[k] - t_s[k - 1]) / tau_s)) * (u[k] - y[k - 1])
    return y


def test_tracking_lag_is_the_delay_plus_the_time_constant() -> None:
    """A delay D and a first-order lag τ on a slow motion: the best-aligning delay is D + τ (a first-order lag
    delays a signal of frequency ω by τ / (1 + ω²τ²): 0.2 % less than τ here), within half a sample period (the
    discrete lag takes each sample at once: 1 ms) and the lag's resolution (0.25 ms)."""
    t = np.arange(0, 6, 0.002)  # [s] 500 Hz commands
    u = np.stack([0.5 * np.sin(2 * np.pi * 0.5 * t + k) for k in range(3)], axis=1)
    delay, tau = 0.040, 0.020
    measured_t = t[t > delay] + 0.0
    shifted = np.stack([np.interp(measured_t - delay, t, u[:, j]) for j in range(3)], axis=1)
    y = np.stack([first_order(measured_t, shifted[:, j], tau) for j in range(3)], axis=1)
    figures = tracking_figures((t * 1e9).astype(np.int64), u, (measured_t * 1e9).astype(np.int64), y, ["a", "b", "c"])
    assert abs(figures["lag_ms"] - 60.0) <= 1.25, figures["lag_ms"]
    assert figures["error_at_lag_rad"]["rms_all"] < 0.1 * figures["error_rad"]["rms_all"]
    expected = np.sqrt(np.mean((u[:, 0] - np.interp(t - 0.060, t, u[:, 0])) ** 2))  # error of a 60 ms delay
    assert figures["error_rad"]["rms"]["a"] == pytest.approx(expected, rel=0.1)


class StandIn(JsonLinesProcess):
    """tests/ros2_robot_standin.py in a subprocess; `stop()` gives its last line, what it measured."""

    def __init__(self, args: list[str], env: dict[str, str]):
        super().__init__("ros2_robot_standin.py", args, env)

    def stop(self) -> dict:
        code = self.terminate()
        assert code == 0, self.popen.stderr.read()[-2000:] if self.popen.stderr else ""
        return self.lines[-1]


def recorded(mcap: Path, suffix: str, kind):
    return [kind.FromString(r.data) for r in iter_recorded(mcap) if r.topic.endswith(suffix)]


@pytest.mark.graph
def test_a_robot_stand_in_closes_the_loop(tmp_path: Path) -> None:
    """The stand-in follows the commands with a 40 ms delay and a 20 ms first-order lag, answers bad states of
    each class first, and goes silent 4 s after the first command. The summary's lag is D + τ = 60 ms plus what
    the path adds: the command's way to the stand-in, whose mean the stand-in measures (from the PH frame's
    capture: an upper bound of the way from the mapper's publication, where the lag starts; a few ms on a quiet
    host, tens on a loaded one), and its period (4 ms at 250 Hz, 2 on average; a least-squares alignment follows
    the mean delay). Accepted: D + τ − 5 ms ≤ lag ≤ D + τ + that mean + 10 ms. The error at zero lag is what the
    found lag makes of the recorded commands (|c(t) − c(t − lag)|), within 25 % (the first-order lag is not a pure
    delay)."""
    delay_ms, tau_ms = 40.0, 20.0
    env = {**os.environ, **ros_environment(11), **graph_settings("ros2"), "PYTHONPATH": str(ROOT)}
    stand_in = StandIn(["--delay-ms", str(delay_ms), "--tau-ms", str(tau_ms), "--bad", "--silent-after", "4"], env)
    out = tmp_path / "run"
    try:
        result = handmap(
            "run", "--hand", "allegro", "--robot", "ros2", "--mode", "joint", "--rate", "200",
            "--seconds", "6", "--out", str(out), "--ros2-wait", str(GIVE_UP_S), "--json",
            env=env,
        )  # fmt: skip
    finally:
        standin_report = stand_in.stop()
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    log = (out / "services.log").read_text()
    assert not any(line.startswith("sim-allegro") for line in log.splitlines())  # the robot took its place
    robot = summary["robot"]["allegro"]
    print("robot", json.dumps(robot), "stand-in", json.dumps(standin_report))
    assert robot["measured_by"] == "ros2:/joint_states"
    assert robot["states"] > 100 and robot["rate_hz"] > 100
    tracking = robot["tracking"]
    lag = tracking["lag_ms"]
    way_ms = standin_report["end_to_end_us"]["mean"] / 1e3
    assert delay_ms + tau_ms - 5 <= lag <= delay_ms + tau_ms + way_ms + 10, (lag, way_ms)
    commands = sorted(recorded(out / "session.mcap", "/th/allegro/command", JointCommand), key=lambda c: c.header.seq)
    t = np.array([c.header.stamp_ns for c in commands], dtype=float)
    q = np.array([c.positions for c in commands])
    inner = (t > t[0] + lag * 1e6) & (t < t[-1])
    predicted = np.sqrt(
        np.mean([(q[inner, j] - np.interp(t[inner] - lag * 1e6, t, q[:, j])) ** 2 for j in range(q.shape[1])])
    )
    assert tracking["error_rad"]["rms_all"] == pytest.approx(predicted, rel=0.25)
    # Aligned, the error is smaller; how much smaller is the path's jitter's business (a quiet host: under half,
    # beside two CPU burners the command's way to the stand-in spread from 34 ms at p50 to 1.2 s at p99).
    assert tracking["error_at_lag_rad"]["rms_all"] < tracking["error_rad"]["rms_all"]
    assert robot["stale"] and robot["stale_at_end"] and robot["stale_states"] > 0  # it went silent
    rejected = summary["rejected_by_service"]["ros2"]
    assert rejected == {"joint_names": 1, "joint_count": 1, "nonfinite": 1, "timestamp": 1}, rejected
    assert standin_report["bad"] == 4
    fingers = robot["tips_mm"]
    assert set(fingers) == {"index", "middle", "ring"} and all(v["min"] > 0 for v in fingers.values())


@pytest.mark.graph
def test_a_glove_on_ros2_is_the_sessions_input(tmp_path: Path) -> None:
    """A real rclpy publisher of the PH's joints (tests/ros2_glove.py, its own joint order, one bad message
    first) drives the session: every recorded PH frame is one the glove sent, in canonical order, stamped with
    its stamp; every glove message between the first and the last recorded frame is recorded; the bad one is
    rejected and counted; the hand is mapped."""
    env = {**os.environ, **ros_environment(12), **graph_settings("ros2"), "PYTHONPATH": str(ROOT)}
    glove = subprocess.Popen(
        [sys.executable, str(ROOT / "tests" / "ros2_glove.py"), "--topic", "/glove/joint_states", "--bad"],
        env=env,
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    out = tmp_path / "run"
    try:
        result = handmap(
            "run", "--hand", "allegro", "--input", "ros2:/glove/joint_states", "--mode", "joint",
            "--rate", "100", "--seconds", "3", "--out", str(out), "--json",
            env=env,
        )  # fmt: skip
    finally:
        glove.terminate()
        stdout, stderr = glove.communicate(timeout=30)
    assert glove.returncode == 0, stderr[-2000:]
    assert result.returncode == 0, result.stderr[-3000:]
    summary = json.loads(result.stdout)
    sent = {stamp: q for stamp, q in json.loads(stdout.splitlines()[-1])["published"]}
    log = (out / "services.log").read_text()
    assert not any(line.startswith("source") for line in log.splitlines())  # the glove took the source's place
    from shared.wire.messages import HandJoints

    frames = recorded(out / "session.mcap", "/ph/joints", HandJoints)
    assert len(frames) > 100
    stamps = [f.lineage.source_stamp_ns for f in frames]
    for frame in frames:
        assert list(frame.positions) == sent[frame.lineage.source_stamp_ns]
    between = [s for s in sent if stamps[0] <= s <= stamps[-1]]
    assert sorted(stamps) == sorted(between)  # none lost, none twice
    assert summary["rejected_by_service"]["ros2"] == {"joint_names": 1}
    assert len(recorded(out / "session.mcap", "/th/allegro/command", JointCommand)) > 100


def test_robot_option_names_the_hand_and_topic_or_says_what_is_wrong() -> None:
    from shared.apps.cli.up_cmd import robot_topics
    from shared.core.errors import HandmapError

    assert robot_topics(["ros2"], ["allegro"]) == {"allegro": "/joint_states"}
    assert robot_topics(["allegro=ros2:/allegro/joint_states"], ["allegro", "dlr_hit2"]) == {
        "allegro": "/allegro/joint_states"
    }
    wrong = {
        "expected [HAND=]ros2[:TOPIC]": (["gazebo"], ["allegro"]),
        "say which": (["ros2"], ["allegro", "dlr_hit2"]),
        "is not one of the hands": (["dlr_hit2=ros2"], ["allegro"]),
        "given twice": (["ros2", "allegro=ros2:/other"], ["allegro"]),
        "absolute ROS 2 topic name": (["ros2:joint states"], ["allegro"]),
    }
    for message, (items, hands) in wrong.items():
        with pytest.raises(HandmapError, match=message.replace("[", r"\[").replace("]", r"\]")):
            robot_topics(items, hands)


def test_input_ros2_takes_a_topic_and_no_keypoint_options() -> None:
    import argparse

    from shared.apps.cli.input_options import check_input_options, input_settings, ros2_input_services
    from shared.core.errors import HandmapError

    def args(**given) -> argparse.Namespace:
        keys = ("input", "input_side", "input_rate", "hand_model", "filter", "pinch_calibration")
        return argparse.Namespace(**{k: given.get(k) for k in keys})

    ok = args(input="ros2:/glove/joint_states")
    spec = check_input_options(ok)
    assert (spec.kind, spec.path) == ("ros2", "/glove/joint_states")
    assert input_settings(ok) == {"HANDMAP_ROS2_INPUT_TOPIC": "/glove/joint_states"}
    assert ros2_input_services(spec) == (["ros2"], ["source"])
    with pytest.raises(HandmapError, match="--input-side is for keypoint inputs"):
        check_input_options(args(input="ros2:/glove", input_side="left"))
    with pytest.raises(HandmapError, match="absolute ROS 2 topic name"):
        check_input_options(args(input="ros2:glove"))


def test_session_metrics_summarize_a_robot_beside_its_commands() -> None:
    """Commands at 200 Hz; the robot's states at 100 Hz, measuring the command of 30 ms before, received 2 ms after
    their measurement, then two stale repeats: the robot block says so."""
    from shared.nodes.figures.session import SessionMetrics
    from shared.wire.messages import HandState
    from shared.wire.transport.keys import Keys

    keys = Keys("s")
    metrics = SessionMetrics(keys)
    kin = load_hand("allegro")
    low, high = kin.lower, kin.upper

    def q_at(t_s: float) -> np.ndarray:
        return low + (0.5 - 0.3 * np.cos(2 * np.pi * 0.5 * t_s)) * (high - low)

    t0 = 1_700_000_000_000_000_000
    first_state = HandState(hand="allegro", measured_by="ros2:/joint_states", measured_stamp_ns=t0)
    first_state.header.seq, first_state.header.stamp_ns, first_state.header.publisher = 1, t0 + 2 * MS, "ros2"
    first_state.positions.extend(q_at(-0.030).tolist())
    metrics.add(keys.state("allegro"), first_state, t0)  # the robot is known from its first state on
    for i in range(1, 1200):  # 6 s of commands
        t = t0 + i * 5 * MS
        command = JointCommand(hand="allegro", positions=q_at(i * 0.005).tolist())
        command.header.seq, command.header.stamp_ns, command.header.publisher = i, t, "mapper-allegro"
        metrics.add(keys.command("allegro"), command, t)
    node = RobotStateNode("allegro", 100 * MS)
    seq = 1
    for i in range(1, 600):
        t = t0 + i * 10 * MS
        state = node.on_joint_state(joint_state(kin, q_at(i * 0.010 - 0.030), t), t + 2 * MS)
        assert state is not None
        seq += 1
        state.header.seq, state.header.stamp_ns, state.header.publisher = seq, t + 2 * MS, "ros2"
        metrics.add(keys.state("allegro"), state, t)
    for k in range(2):  # the robot went silent
        stale = node.tick(t + (150 + 50 * k) * MS)
        assert stale is not None and stale.state_stale
        seq += 1
        stale.header.seq, stale.header.stamp_ns, stale.header.publisher = seq, t + (150 + 50 * k) * MS, "ros2"
        metrics.add(keys.state("allegro"), stale, t)
    robot = metrics.summary()["robot"]["allegro"]
    assert robot["states"] == 600 and robot["rate_hz"] == pytest.approx(100.0, rel=1e-3)
    assert robot["age_us"]["p50"] == pytest.approx(2000.0)
    assert robot["stale"] and robot["stale_at_end"] and robot["stale_states"] == 2 and robot["went_stale"] == 1
    tracking = robot["tracking"]
    assert tracking["lag_ms"] == pytest.approx(30.0, abs=0.25)
    assert tracking["error_at_lag_rad"]["rms_all"] < 1e-3 < tracking["error_rad"]["rms_all"]
    assert set(tracking["error_rad"]["rms"]) == set(kin.joint_names)
    assert set(robot["tips_mm"]) == {"index", "middle", "ring"}
    assert metrics.summary()["rates_hz"]["th/allegro/state"]["held"] == 2  # the repeats are not in the rate
