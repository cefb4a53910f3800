"""Keypoint inputs with two hands, in process on a fake clock: a two-hand keypoint file read in both layouts (one
file with `sides`, a file per side), each hand routed to the node of its PH and published on that PH's keys, a
hand lost and found again while the other goes on, and MediaPipe's handedness labels checked against the hands'
shape.

Real data: tests/data/human holds one right hand. The left hand here is that right hand mirrored (x → −x, what a
mirror shows): every test that needs a left hand says so; the right hand's keypoints are the real ones,
unmirrored.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared.core.errors import MessageError
from shared.models.human.input_sources import FileInput, InputError, check_input, parse_input
from shared.models.human.keypoint_files import KeypointFileError, load_hands, load_keypoints
from shared.models.human.palm import mirror
from shared.nodes.base import Envelope
from shared.nodes.keypoints import KeypointConfig, KeypointNode, hand_frames
from shared.wire.messages import Stamper
from shared.wire.transport.keys import ph

DATA = Path(__file__).resolve().parent / "data" / "human" / "keypoints_mediapipe.npz"
T0 = 1_800_000_000_000_000_000  # [ns] the fake clock's start
FRAMES = 60  # 2 s at 30 Hz
BOTH = {"left": "left", "right": "right"}  # PH side -> the person's hand: each hand drives its own side


@pytest.fixture(scope="module")
def right() -> np.ndarray:
    """(FRAMES, 21, 3) [m] the real right hand's MediaPipe world landmarks, as recorded."""
    with np.load(DATA) as z:
        return z["world_landmarks_m"][:FRAMES]


@pytest.fixture(scope="module")
def left(right) -> np.ndarray:
    """A left hand: the real right hand mirrored (x negated), reversed in time so the two hands differ."""
    return mirror(right[::-1])


def _two_hand_files(tmp_path: Path, left: np.ndarray, right: np.ndarray, detected: np.ndarray) -> list[str]:
    """The same two hands in both layouts: one file (T, 2, 21, 3) with sides, and a file per side."""
    both = tmp_path / "both.npz"
    np.savez(both, keypoints=np.stack([left, right], axis=1), sides=["left", "right"], fps=30.0, detected=detected)
    np.savez(tmp_path / "l.npz", world_landmarks_m=left, fps=30.0, detected=detected[:, 0])
    np.savez(tmp_path / "r.npz", world_landmarks_m=right, fps=30.0, detected=detected[:, 1])
    return [str(both), f"left={tmp_path / 'l.npz'};right={tmp_path / 'r.npz'}"]


def test_a_two_hand_file_reads_the_same_in_both_layouts(tmp_path, left, right) -> None:
    detected = np.ones((FRAMES, 2), dtype=bool)
    detected[10:15, 0] = False  # the left hand out of view for five frames
    played = []
    for value in _two_hand_files(tmp_path, left, right, detected):
        spec = parse_input(value)
        check_input(spec)
        source = FileInput(spec, hands=("left", "right"))
        assert source.rate_hz == 30.0 and source.duration_s == pytest.approx(FRAMES / 30)
        played.append(list(source.frames()))
    one_file, per_side = played
    assert len(one_file) == len(per_side) == FRAMES
    for k, (a, b) in enumerate(zip(one_file, per_side, strict=True)):
        assert a.t == b.t == pytest.approx(k / 30) and set(a.payload) == set(b.payload) == {"left", "right"}
        assert np.array_equal(a.payload["right"], right[k])
        if detected[k, 0]:
            assert np.array_equal(a.payload["left"], b.payload["left"]) and np.array_equal(a.payload["left"], left[k])
        else:
            assert a.payload["left"] is None and b.payload["left"] is None
    per_side_label = parse_input(_two_hand_files(tmp_path, left, right, detected)[1]).label
    assert per_side_label == "input files left=l.npz right=r.npz"
    # One side of a two-hand file, by name; the one-hand reader refuses to guess which.
    assert np.array_equal(load_keypoints(tmp_path / "both.npz", side="right").points, right)
    with pytest.raises(KeypointFileError, match=r"holds the hands left, right \(sides\), no side was given"):
        load_keypoints(tmp_path / "both.npz")


def test_per_side_files_at_their_own_rates_merge_in_time(tmp_path, left, right) -> None:
    np.savez(tmp_path / "l.npz", keypoints=left[:10], fps=10.0)
    np.savez(tmp_path / "r.npz", keypoints=right[:20], fps=20.0)
    source = FileInput(parse_input(f"left={tmp_path / 'l.npz'};right={tmp_path / 'r.npz'}"), hands=("left", "right"))
    frames = list(source.frames())
    assert [f.t for f in frames] == pytest.approx(np.arange(20) / 20.0)  # the 10 Hz frames fall on every other
    assert [sorted(f.payload) for f in frames[:3]] == [["left", "right"], ["right"], ["left", "right"]]
    assert source.rate_hz == 20.0


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (dict(keypoints=np.zeros((3, 2, 21, 3)), fps=30.0), r"expected \(T, 21, 3\).*sides=\['left', 'right'\]"),
        (dict(keypoints=np.zeros((3, 2, 21, 3)), sides=["left", "left"], fps=30.0), "two distinct"),
        (dict(keypoints=np.zeros((3, 2, 21, 3)), sides=["left", "up"], fps=30.0), "two distinct"),
        (dict(keypoints=np.zeros((3, 21, 3)), sides=["left", "right"], fps=30.0), r"expected \(T, 2, 21, 3\)"),
        (
            dict(keypoints=np.zeros((3, 2, 21, 3)), sides=["left", "right"], fps=30.0, detected=np.ones(3)),
            r"detected has shape \(3,\), expected \(3, 2\)",
        ),
    ],
)
def test_bad_two_hand_files_say_what_is_wrong(tmp_path, content, match) -> None:
    path = tmp_path / "bad.npz"
    np.savez(path, **content)
    with pytest.raises(KeypointFileError, match=match):
        load_hands(path)


def test_inputs_that_lack_a_hand_asked_for_are_refused(tmp_path, left, right) -> None:
    np.savez(tmp_path / "one.npz", keypoints=right, fps=30.0)
    np.savez(tmp_path / "both.npz", keypoints=np.stack([left, right], 1), sides=["left", "right"], fps=30.0)
    with pytest.raises(InputError, match=r"one hand's keypoints \(T, 21, 3\), and this source fits both"):
        FileInput(parse_input(str(tmp_path / "one.npz")), hands=("left", "right"))
    with pytest.raises(InputError, match="no keypoints of the left hand"):
        FileInput(parse_input(f"right={tmp_path / 'one.npz'}"), hands=("left", "right"))
    with pytest.raises(InputError, match="the left hand's file is not used"):
        FileInput(parse_input(f"left={tmp_path / 'one.npz'};right={tmp_path / 'one.npz'}"), hands=("right",))
    with pytest.raises(InputError, match=r"holds the hands left, right, not left alone"):
        check_input(parse_input(f"left={tmp_path / 'both.npz'}"))
    with pytest.raises(InputError, match="one input per side is for keypoint files"):
        parse_input("left=clip.mp4;right=b.npz")
    with pytest.raises(InputError, match="a side named twice"):
        parse_input("left=a.npz;left=b.npz")
    # A one-hand session takes the hand it is asked for from a two-hand file.
    frame = next(FileInput(parse_input(str(tmp_path / "both.npz")), hands=("left",)).frames())
    assert set(frame.payload) == {"left"} and np.array_equal(frame.payload["left"], left[0])


class Sides:
    """Two keypoint nodes, one a PH side, each fed by the person's hand of its side, driven through the node
    protocol as the source drives them: an input frame's hands → `hand_frames` → each PH's keypoints stream."""

    def __init__(self, **config):
        self.nodes = {side: KeypointNode(KeypointConfig(side=side, ph_side=side, **config)) for side in BOTH}
        self.stamper = Stamper("source")
        self.k = 0

    def feed(self, hands: dict) -> dict[str, list[Envelope]]:
        """One input frame at 30 Hz: what each PH's node published."""
        capture = T0 + self.k * 33_333_333
        self.k += 1
        out: dict[str, list[Envelope]] = {side: [] for side in BOTH}
        for ph_side, msg in hand_frames(hands, BOTH, capture):
            self.stamper.stamp(msg, capture)
            out[ph_side] += self.nodes[ph_side].step([Envelope(ph(ph_side, "keypoints"), msg)], capture)
        return out


def test_each_hand_drives_the_ph_of_its_side_on_its_keys(left, right) -> None:
    """The right PH from the real right hand as recorded; the left PH from the mirrored one. The PHs have the
    same joints, so the left hand mirrored gives the left PH exactly the angles the right hand gives the right."""
    sides = Sides()
    for k in range(20):
        out = sides.feed({"left": mirror(right[k]), "right": right[k]})
    assert [e.stream for e in out["right"]] == ["ph/joints", "ph/fit"]
    assert [e.stream for e in out["left"]] == ["ph/left/joints", "ph/left/fit"]
    (rj, rf), (lj, lf) = (e.message for e in out["right"]), (e.message for e in out["left"])
    assert (rj.hand, rj.side, rf.side) == ("paradigmatic", "right", "right")
    assert (lj.hand, lj.side, lf.side) == ("paradigmatic_left", "left", "left")
    assert np.allclose(lj.positions, rj.positions, atol=1e-9)
    assert all(node.rejections.total == 0 and node.figures.frames == 20 for node in sides.nodes.values())
    # A frame on the left PH's key that says it is a right hand is rejected there, and named.
    right_on_left = hand_frames({"right": right[20]}, {"left": "right"}, T0 + 10**9)
    _, msg = next(right_on_left)
    node = sides.nodes["left"]
    assert list(node.step([Envelope("ph/left/keypoints", msg)], T0)) == []
    assert node.rejections.counts == {"wrong_side": 1}
    with pytest.raises(MessageError, match=r"right hand on ph/left/keypoints, which carries the left hand's"):
        node._points(msg)


def test_a_hand_lost_and_found_again_holds_while_the_other_goes_on(left, right) -> None:
    """The left hand (the real right one mirrored) leaves the view for frames 20–29 and comes back; the right
    hand (real, unmirrored) is seen throughout."""
    gone = range(20, 30)
    sides, steady = Sides(filter=True), Sides(filter=True)  # `steady` never loses the left hand
    published: dict[str, list] = {"left": [], "right": []}
    found_residual, steady_residual = [], []
    for k in range(FRAMES):
        hands = {"left": None if k in gone else left[k], "right": right[k]}
        out = sides.feed(hands)
        reference = steady.feed({"left": left[k], "right": right[k]})
        for side in BOTH:
            published[side] += [(k, e.message) for e in out[side] if e.stream == ph(side, "joints")]
        fits = [e.message for e in out["left"] if e.stream == "ph/left/fit"]
        if fits and k >= gone.stop:
            found_residual.append(np.median(fits[0].residual_m))
            steady_residual.append(np.median(reference["left"][1].message.residual_m))
        if k not in gone:
            assert len(out["left"]) == 2  # a frame and its fit
        if k < gone.start:
            assert out["left"][0].message.positions == reference["left"][0].message.positions
        # The right hand goes on as if nothing happened to the left.
        assert out["right"][0].message.positions == reference["right"][0].message.positions
    left_node, right_node = sides.nodes["left"], sides.nodes["right"]
    assert left_node.no_hand == len(gone) and right_node.no_hand == 0
    assert left_node.frames == right_node.frames == FRAMES  # every frame came, the lost ones as no_hand
    assert [k for k, _ in published["left"]] == [k for k in range(FRAMES) if k not in gone]
    assert len(published["right"]) == FRAMES and left_node.rejections.total == right_node.rejections.total == 0
    # Found again: its frames fit again, from the keypoints frame they come from, within the PH's limits.
    k, found = next((k, msg) for k, msg in published["left"] if k >= gone.stop)
    assert k == gone.stop and found.lineage.source_stamp_ns == T0 + k * 33_333_333
    q = np.array(found.positions)
    assert np.all(q >= left_node.fitter.ph.lower) and np.all(q <= left_node.fitter.ph.upper)
    # and fits as well as a hand never lost (median residual 2.0 against 3.2 mm here; the filter's lag after
    # the gap differs, so the angles do not match to the bit).
    assert len(found_residual) == FRAMES - gone.stop
    assert np.median(found_residual) < np.median(steady_residual) + 0.001


def _tracked(points: np.ndarray, label: str, score: float = 0.9):
    from shared.models.human.video import TrackedHand

    return TrackedHand(points, np.zeros((21, 3)), label, score)


def test_tracker_labels_are_checked_against_the_hands_shape(right) -> None:
    """MediaPipe's labels can swap; the shape cannot. The real right hand and its mirror image (a left hand)."""
    from shared.models.human.keypoint_checks import geometric_side
    from shared.models.human.video import assign_sides

    real, mirrored = right[30], mirror(right[30])
    assert geometric_side(real)[0] == "right" and geometric_side(mirrored)[0] == "left"
    by_side, relabelled = assign_sides([_tracked(real, "right"), _tracked(mirrored, "left")])
    assert relabelled == 0 and by_side["right"].points is real and by_side["left"].points is mirrored
    by_side, relabelled = assign_sides([_tracked(real, "left"), _tracked(mirrored, "right")])  # both swapped
    assert relabelled == 2 and by_side["right"].points is real and by_side["left"].points is mirrored
    # A hand too flat to tell keeps its label; two claims of one side: the weaker case takes the other side.
    flat = real.copy()
    flat[:, 2] = 0.0  # (MediaPipe's z is depth: in the image plane the palm frame's z vanishes)
    origin_side, margin = geometric_side(flat)
    assert origin_side is None and margin < 0.006
    by_side, relabelled = assign_sides([_tracked(flat, "left"), _tracked(real, "right")])
    assert relabelled == 0 and by_side["left"].points is flat
    by_side, relabelled = assign_sides([_tracked(flat, "right"), _tracked(real, "right")])
    assert relabelled == 1 and by_side["right"].points is real and by_side["left"].points is flat
    by_side, _ = assign_sides([_tracked(real, "right")])
    assert list(by_side) == ["right"]


def test_two_hands_in_a_real_video_each_drive_their_side_and_one_leaves_the_view(tmp_path) -> None:
    """MediaPipe with two hands on the real video beside its mirror image: the left hand is the real right hand
    mirrored (the image flipped left to right). The mirrored half is blanked for frames 10–19: the left hand
    leaves the view and comes back, while the right one goes on."""
    pytest.importorskip("mediapipe", reason="video input needs the video extra")
    import cv2

    from shared.models.human.input_sources import VideoInput

    human = DATA.parent
    source = cv2.VideoCapture(str(human / "human_hand_video.mp4"))
    clip, frames, gone = tmp_path / "two.mp4", 30, range(10, 20)
    writer = None
    for k in range(frames):
        ok, bgr = source.read()
        assert ok
        other = np.full_like(bgr, 128) if k in gone else bgr[:, ::-1]
        two = np.concatenate([bgr, other], axis=1)
        writer = writer or cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"mp4v"), 30.0, two.shape[1::-1])
        writer.write(two)
    writer.release()
    source.release()
    video = VideoInput(parse_input(str(clip)), str(human / "hand_landmarker.task"), hands=("left", "right"))
    sides, relabelled, seen = Sides(filter=True), 0, {"left": [], "right": []}
    try:
        for frame in video.frames():
            detection = video.detect(frame)
            relabelled += detection.relabelled
            for side, points in detection.hands.items():
                seen[side].append(points)
            sides.feed(detection.hands)
    finally:
        video.close()
    left_node, right_node = sides.nodes["left"], sides.nodes["right"]
    assert [k for k, p in enumerate(seen["left"]) if p is None] == list(gone)
    assert all(p is not None for p in seen["right"]) and relabelled == 0
    assert left_node.no_hand == len(gone) and right_node.no_hand == 0
    assert left_node.figures.frames == frames - len(gone) and right_node.figures.frames == frames
    assert left_node.rejections.total == right_node.rejections.total == 0
    # Each hand is where its side says: the right PH's keypoints are the real hand's (the legacy extraction of the
    # same frames, within a few mm), the left PH's its mirror image.
    with np.load(DATA) as z:
        legacy = z["world_landmarks_m"][:frames]
    right_points, shown = np.array(seen["right"]), [k for k in range(frames) if k not in gone]
    assert np.median(np.linalg.norm(right_points - legacy, axis=2)) < 0.005
    left_points = np.array([seen["left"][k] for k in shown])
    assert np.median(np.linalg.norm(left_points - mirror(legacy[shown]), axis=2)) < 0.01


def test_which_hand_drives_which_ph_and_each_sides_pinch_calibration(tmp_path, left, right) -> None:
    """Both sides: each hand its own PH (and `--input-side` is refused); one side: the `--input-side` hand, by
    default the PH's own. A two-hand calibration file calibrates each hand from its own keypoints (the left: the
    real right hand mirrored)."""
    import argparse

    from services.source.keypoint_input import contact_distance, hands_by_ph
    from shared.core.errors import ParameterError

    def args(sides, input_side=None, calibration=None):
        return argparse.Namespace(sides=sides, input_side=input_side, pinch_calibration=calibration, contact_mm=10.0)

    assert hands_by_ph(args(("left", "right"))) == {"left": "left", "right": "right"}
    assert hands_by_ph(args(("left",))) == {"left": "left"}
    assert hands_by_ph(args(("right",), "left")) == {"right": "left"}  # a left hand mirrored into the right PH
    with pytest.raises(ParameterError, match="--input-side left with --sides left,right"):
        hands_by_ph(args(("left", "right"), "left"))
    with np.load(DATA) as z:
        clip = z["world_landmarks_m"]  # the whole clip: the person touches the thumb to each finger
    one, both = tmp_path / "one.npz", tmp_path / "both.npz"
    np.savez(one, keypoints=clip, fps=30.0)
    np.savez(both, keypoints=np.stack([mirror(clip), clip], axis=1), sides=["left", "right"], fps=30.0)
    alone = contact_distance(args(("right",), calibration=str(one)), "right")
    per_side = {side: contact_distance(args(("left", "right"), calibration=str(both)), side, True) for side in BOTH}
    assert per_side["right"] == per_side["left"] == alone and alone != (0.01,) * 4  # the mirror: the same hand
    with pytest.raises(ParameterError, match="one hand's keypoints, and this source fits both hands"):
        contact_distance(args(("left", "right"), calibration=str(one)), "left", True)
