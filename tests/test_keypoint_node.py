"""The keypoint source's node in process, on a fake clock, on the real MediaPipe keypoints of tests/data/human:
bad frames counted by reason and never forwarded (and leaving no trace), frames without a hand held, a left hand
mirrored, the filter on and off, the lineage the mapper carries into its command, and the summary's input block.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared.models.hands import load_hand
from shared.models.human.layouts import OPENXR26_TO_MEDIAPIPE21
from shared.models.human.palm import mirror
from shared.nodes.base import Envelope
from shared.nodes.figures.keypoint_input import KeypointInputMetrics
from shared.nodes.figures.session import SessionMetrics
from shared.nodes.keypoints import KeypointConfig, KeypointNode, keypoints_message
from shared.nodes.mapper import MapperConfig, MapperNode
from shared.wire.messages import Control, HandState, JointCommand, KeypointFit, Stamper
from shared.wire.transport.keys import Keys

DATA = Path(__file__).resolve().parent / "data" / "human" / "keypoints_mediapipe.npz"
MS = 1_000_000  # [ns]
T0 = 1_800_000_000_000_000_000  # [ns] the fake clock's start (wall-clock-like, so stamps pass the age check)
PERIOD = 33_333_333  # [ns] 30 Hz


@pytest.fixture(scope="module")
def real() -> np.ndarray:
    """(621, 21, 3) [m] MediaPipe world landmarks of a real right hand."""
    with np.load(DATA) as z:
        return z["world_landmarks_m"]


class Tracker:
    """Stamped HandKeypoints frames on the fake clock, one period apart."""

    def __init__(self, side: str = "right"):
        self.side, self.stamper, self.k = side, Stamper("tracker"), 0

    def frame(self, points, layout: str = "mediapipe21", side: str | None = None):
        capture = T0 + self.k * PERIOD
        self.k += 1
        msg = keypoints_message(points, self.side if side is None else side, capture, layout)
        self.stamper.stamp(msg, capture + 100_000)
        return msg


def feed(node: KeypointNode, tracker: Tracker, frames) -> list:
    return [node.on_keypoints(tracker.frame(p), T0) for p in frames]


def test_real_frames_give_ph_frames_within_limits_linked_to_their_keypoints(real) -> None:
    node, tracker = KeypointNode(KeypointConfig(input="file")), Tracker()
    msg = tracker.frame(real[0])
    out = node.on_keypoints(msg, T0)
    ph = node.fitter.ph
    q = np.array(out.joints.positions)
    assert out.joints.hand == "paradigmatic" and q.shape == (20,)
    assert np.all(q >= ph.lower) and np.all(q <= ph.upper)
    # End to end starts where the keypoints were taken: their capture stamp, not the PH frame's publication.
    assert out.joints.lineage.source_seq == msg.header.seq
    assert out.joints.lineage.source_stamp_ns == msg.capture_stamp_ns == T0
    fit = out.fit
    assert fit.input == "file" and fit.lineage == out.joints.lineage and fit.fit_us > 0
    assert len(fit.keypoints_m) == len(fit.fitted_m) == 63 and len(fit.residual_m) == 21
    assert len(fit.human_distance_m) == len(fit.ph_distance_m) == 4
    # Palm frame: the wrist at the origin, the middle MCP along +y.
    points = np.reshape(fit.keypoints_m, (21, 3))
    assert np.allclose(points[0], 0.0) and points[9, 1] > 0.05 and abs(points[9, 0]) < 1e-9


def test_the_mapper_carries_the_keypoints_lineage_into_its_command(real) -> None:
    node, tracker = KeypointNode(KeypointConfig()), Tracker()
    out = node.on_keypoints(tracker.frame(real[0]), T0)
    Stamper("source").stamp(out.joints, T0 + 2 * MS)
    mapper = MapperNode(MapperConfig("allegro", overrides={"mode": "joint"}))
    command = mapper.on_frame(out.joints, T0 + 3 * MS)
    assert command.lineage.source_seq == 1 and command.lineage.source_stamp_ns == T0
    assert command.lineage.mapper_received_ns == T0 + 3 * MS


def _bad(real: np.ndarray) -> dict:
    p = real[5]
    nan = p.copy()
    nan[7, 1] = np.nan
    return {
        "point_count": dict(points=p[:20]),
        "nonfinite": dict(points=nan),
        "all_zero": dict(points=np.zeros((21, 3))),
        "bone_length": dict(points=p * 10.0),
        "wrong_side": dict(points=mirror(p)),  # a left hand where a right one is fitted
        "layout": dict(points=p, layout="kinect25"),
    }


@pytest.mark.parametrize("reason", ["point_count", "nonfinite", "all_zero", "bone_length", "wrong_side", "layout"])
def test_bad_frames_are_counted_by_reason_never_forwarded_and_leave_no_trace(real, reason: str) -> None:
    config = KeypointConfig(filter=True)
    clean, dirty = KeypointNode(config), KeypointNode(config)
    t_clean, t_dirty = Tracker(), Tracker()
    feed(clean, t_clean, real[:5])
    feed(dirty, t_dirty, real[:5])
    bad = t_dirty.frame(**_bad(real)[reason])
    t_clean.frame(real[5])  # the clean stream skips the same instant
    assert dirty.on_keypoints(bad, T0) is None
    assert dirty.rejections.counts == {reason: 1}
    # The bad frame changed nothing: the next good frame fits as if it had never come.
    a = clean.on_keypoints(t_clean.frame(real[6]), T0)
    b = dirty.on_keypoints(t_dirty.frame(real[6]), T0)
    assert np.array_equal(a.joints.positions, b.joints.positions)


def test_a_frame_labelled_with_the_other_side_is_rejected(real) -> None:
    node, tracker = KeypointNode(KeypointConfig(side="right")), Tracker()
    assert node.on_keypoints(tracker.frame(real[0], side="left"), T0) is None
    assert node.rejections.counts == {"wrong_side": 1}


def test_time_going_backwards_is_rejected(real) -> None:
    node, tracker = KeypointNode(KeypointConfig(filter=True)), Tracker()
    feed(node, tracker, real[:3])
    late = tracker.frame(real[3])
    late.capture_stamp_ns = T0  # taken before the frames already fitted
    assert node.on_keypoints(late, T0) is None
    assert node.rejections.counts == {"time_backwards": 1}


def test_a_frame_without_a_hand_is_counted_and_holds_the_last_fit(real) -> None:
    node, tracker = KeypointNode(KeypointConfig()), Tracker()
    first = node.on_keypoints(tracker.frame(real[0]), T0)
    assert node.on_keypoints(tracker.frame(None), T0) is None
    assert node.no_hand == 1 and node.rejections.total == 0 and node.frames == 2
    assert node.figures.frames == 1  # nothing new was published: the mapper keeps (then holds) the last frame
    after = node.on_keypoints(tracker.frame(real[1]), T0)
    assert after is not None and after.joints.lineage.source_seq > first.joints.lineage.source_seq


def test_a_left_hand_drives_the_right_ph_mirrored(real) -> None:
    right, left = KeypointNode(KeypointConfig(side="right")), KeypointNode(KeypointConfig(side="left"))
    q_right = feed(right, Tracker("right"), real[:40])[-1].joints.positions
    out = feed(left, Tracker("left"), mirror(real[:40]))[-1]
    assert left.rejections.total == 0
    assert np.allclose(out.joints.positions, q_right, atol=1e-9)
    # The fit's points are drawn as the fit saw them: the left hand mirrored into the right PH's palm frame.
    assert np.reshape(out.fit.keypoints_m, (21, 3))[5, 0] > 0  # index MCP on +x, as on a right hand


def test_openxr26_keypoints_are_accepted(real) -> None:
    xr = np.zeros((26, 3))
    xr[OPENXR26_TO_MEDIAPIPE21] = real[0]
    xr[0] = real[0, 9]  # the palm centre (dropped)
    a = KeypointNode(KeypointConfig()).on_keypoints(Tracker().frame(real[0]), T0)
    b = KeypointNode(KeypointConfig()).on_keypoints(Tracker().frame(xr, layout="openxr26"), T0)
    assert np.array_equal(a.joints.positions, b.joints.positions)


def test_the_filter_smooths_a_still_hand_and_is_off_unless_asked(real) -> None:
    rng = np.random.default_rng(0)
    still = real[300] + rng.normal(0.0, 0.002, (60, 21, 3))  # a still hand, 2 mm of tracker noise
    raw = np.array([o.joints.positions for o in feed(KeypointNode(KeypointConfig()), Tracker(), still)])
    node = KeypointNode(KeypointConfig(filter=True, min_cutoff=1.0, beta=0.0))
    smooth = np.array([o.joints.positions for o in feed(node, Tracker(), still)])
    step_raw = np.abs(np.diff(raw[20:], axis=0)).mean()
    step_smooth = np.abs(np.diff(smooth[20:], axis=0)).mean()
    assert step_smooth < step_raw / 3, (step_raw, step_smooth)
    assert KeypointConfig().filter is False and node.filter is not None


def test_nothing_is_fitted_while_paused_until_start(real) -> None:
    node, tracker = KeypointNode(KeypointConfig(paused=True)), Tracker()
    assert node.on_keypoints(tracker.frame(real[0]), T0) is None and node.frames == 0
    node.on_control(Control(action=Control.START))
    assert node.on_keypoints(tracker.frame(real[1]), T0) is not None
    node.on_control(Control(action=Control.STOP))
    assert node.on_keypoints(tracker.frame(real[2]), T0) is None


def test_the_summary_gets_the_input_block(real) -> None:
    keys = Keys("s")
    metrics = SessionMetrics(keys)
    node, tracker = KeypointNode(KeypointConfig(input="file")), Tracker()
    allegro = load_hand("allegro")
    stamper = Stamper("x")
    for i, points in enumerate([*real[:20], None, real[20]]):
        msg = tracker.frame(points)
        metrics.add(keys.ph_keypoints, msg, T0)
        out = node.on_keypoints(msg, T0)
        if out is None:
            continue
        stamper.stamp(out.joints, T0 + i * PERIOD)
        metrics.add(keys.ph_joints, out.joints, T0)
        stamper.stamp(out.fit, T0 + i * PERIOD)
        metrics.add(keys.ph_fit, out.fit, T0)
        command = JointCommand(hand="allegro", positions=allegro.mid_range().tolist())
        stamper.stamp(command, T0 + i * PERIOD)
        metrics.add(keys.command("allegro"), command, T0)
    tips = allegro.tip_positions(allegro.mid_range())
    state = HandState(hand="allegro")
    for finger, tip in zip(allegro.fingers, tips):
        p = state.fingers.add(finger=finger).tip_position
        p.x, p.y, p.z = tip.tolist()
    stamper.stamp(state, T0)
    metrics.add(keys.state("allegro"), state, T0)
    block = metrics.summary()["input"]
    assert {"kind", "frames", "rate_hz", "rejected", "fit_us", "residual_mm", "pinch"} <= set(block)
    assert block["kind"] == "file" and block["frames"] == 22 and block["fitted"] == 21 and block["no_hand"] == 1
    assert set(block["fit_us"]) == {"median", "p99"} and set(block["residual_mm"]) == {"median", "p99", "max"}
    pinch = block["pinch"]["allegro"]
    assert set(pinch) == {"index", "middle", "ring"}
    expected = np.linalg.norm(tips[1:] - tips[0], axis=1) * 1e3
    for v, mm in zip(pinch.values(), expected):
        assert {"human_min_mm", "th_command_min_mm", "th_sim_min_mm"} <= set(v)
        assert v["th_command_min_mm"] == pytest.approx(mm) and v["th_sim_min_mm"] == pytest.approx(mm)
        assert v["human_min_mm"] > 0
    assert "input" not in SessionMetrics(keys).summary()  # a glove session has none


def test_a_pinch_calibration_sets_each_fingers_contact_distance() -> None:
    """`--pinch-calibration`: the real clip's closest thumb–finger distances + 3 mm per finger (those at most
    25 mm), the rest at `--contact-mm`; the node's fit takes the four values; bad values are refused."""
    import argparse

    from services.source.keypoint_input import contact_distance
    from shared.core.errors import ParameterError

    clip = str(Path(__file__).parent / "data" / "human" / "keypoints_mediapipe.npz")
    args = argparse.Namespace(pinch_calibration=clip, input_side="right", contact_mm=10.0)
    per_finger = contact_distance(args)
    assert len(per_finger) == 4 and all(0.003 < c <= 0.025 + 1e-9 or c == 0.010 for c in per_finger)
    assert len(set(per_finger)) > 1, per_finger  # the clip's fingers came to the thumb at different distances
    node = KeypointNode(KeypointConfig(input="file", contact_distance=per_finger))
    assert node.fitter is not None
    assert contact_distance(argparse.Namespace(pinch_calibration=None, contact_mm=12.0)) == pytest.approx(0.012)
    for bad in ((0.01, 0.01), (0.01, -0.01, 0.01, 0.01), float("nan")):
        with pytest.raises(ParameterError):
            KeypointConfig(contact_distance=bad)


def test_the_node_protocol_gives_each_frame_then_its_fit_and_takes_controls(real) -> None:
    """`step`: a keypoint frame in, the PH frame (`ph/joints`) and then its fit (`ph/fit`) out, the command path's
    first; a STOP among the inputs stops the fitting from there on."""
    node, tracker = KeypointNode(KeypointConfig(input="file")), Tracker()
    out = list(node.step([Envelope("ph/keypoints", tracker.frame(real[0]))], T0))
    assert [e.stream for e in out] == ["ph/joints", "ph/fit"]
    assert out[1].message.lineage == out[0].message.lineage
    stopped = [Envelope("control", Control(action=Control.STOP)), Envelope("ph/keypoints", tracker.frame(real[1]))]
    assert list(node.step(stopped, T0 + PERIOD)) == []


def test_each_hands_pinch_is_judged_against_the_side_it_follows() -> None:
    """Two sides fitted: each target hand's person and PH minima are those of the side it follows, and the block
    has each side's own figures; one side alone has no `sides` block."""
    follows = {"allegro": "right", "shadow_left": "left"}
    figures = KeypointInputMetrics(side_of=follows.get)
    for side, human_m in [("right", 0.020), ("left", 0.005), ("right", 0.030)]:
        fit = KeypointFit(input="file", side=side, fit_us=40.0)
        fit.human_distance_m.extend([human_m, human_m + 0.01, human_m + 0.02, human_m + 0.03])
        fit.ph_distance_m.extend([human_m + 0.001] * 4)
        figures.add(fit)
    allegro = load_hand("allegro")
    figures.add(JointCommand(hand="allegro", positions=allegro.mid_range().tolist()))
    block = figures.summary(30.0, {})
    assert block["pinch"]["allegro"]["index"]["human_min_mm"] == pytest.approx(20.0)  # the right hand's, not 5
    assert block["pinch"]["allegro"]["middle"]["ph_min_mm"] == pytest.approx(21.0)
    assert set(block["sides"]) == {"left", "right"}
    assert block["sides"]["left"]["fitted"] == 1 and block["sides"]["right"]["fitted"] == 2
    assert block["sides"]["left"]["pinch"]["ring"]["human_min_mm"] == pytest.approx(25.0)
    assert block["sides"]["right"]["hands"] == ["allegro"] and block["sides"]["left"]["hands"] == []
    one = KeypointInputMetrics()
    one.add(KeypointFit(input="file", side="right", fit_us=40.0))
    assert "sides" not in one.summary(30.0, {})
