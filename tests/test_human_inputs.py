"""Keypoint input: every rejection class, layouts, keypoint files, and (with mediapipe) real video frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.fitting.fit import KeypointFitter
from shared.core.errors import MessageError, ParameterError
from shared.models.human.keypoint_files import KeypointFileError, load_keypoints
from shared.models.human.layouts import OPENXR26, OPENXR26_TO_MEDIAPIPE21, to_mediapipe21

DATA = Path(__file__).parent / "data" / "human"
KEYPOINTS = DATA / "keypoints_mediapipe.npz"


@pytest.fixture(scope="module")
def frames() -> np.ndarray:
    return np.load(KEYPOINTS)["world_landmarks_m"]


@pytest.fixture(scope="module")
def fitter_factory():
    from shared.models.hands import load_hand

    ph = load_hand("paradigmatic")
    return lambda **kw: KeypointFitter(ph, **kw)


def reason(fitter: KeypointFitter, points, t=None) -> str:
    with pytest.raises(MessageError) as info:
        fitter.fit(points, t)
    return info.value.reason


def test_every_bad_input_class_is_rejected_with_its_reason(frames, fitter_factory):
    fitter = fitter_factory()
    good = frames[100]
    assert reason(fitter, good[:20]) == "point_count"
    assert reason(fitter, good.ravel()) == "point_count"
    nan = good.copy()
    nan[7, 1] = np.nan
    assert reason(fitter, nan) == "nonfinite"
    inf = good.copy()
    inf[3, 0] = np.inf
    assert reason(fitter, inf) == "nonfinite"
    assert reason(fitter, np.zeros((21, 3))) == "all_zero"
    assert reason(fitter, good * 5.0) == "bone_length"
    collapsed = good.copy()
    collapsed[8] = collapsed[7]  # a zero-length distal bone
    assert reason(fitter, collapsed) == "bone_length"
    assert reason(fitter, good * [-1.0, 1.0, 1.0]) == "wrong_side"  # a left hand given as right
    assert reason(fitter_factory(side="left"), good) == "wrong_side"
    fitter.fit(good, 1.0)
    assert reason(fitter, frames[101], 0.5) == "time_backwards"
    assert reason(fitter, frames[101], 1.0) == "time_backwards"
    fitter.fit(frames[101], 1.1)  # a rejection leaves the state as it was


def test_messages_name_the_field(frames, fitter_factory):
    fitter = fitter_factory()
    with pytest.raises(MessageError, match=r"keypoints have shape \(20, 3\), expected \(21, 3\)"):
        fitter.fit(frames[0][:20])
    bad = frames[0].copy()
    bad[12] = np.nan
    with pytest.raises(MessageError, match=r"keypoint\(s\) \[12\]"):
        fitter.fit(bad)
    with pytest.raises(MessageError, match="wrist to middle MCP"):
        fitter.fit(frames[0] * 10)


def test_bad_parameters(fitter_factory):
    with pytest.raises(ParameterError, match="side"):
        fitter_factory(side="up")
    with pytest.raises(ParameterError, match="layout"):
        fitter_factory(layout="kinect25")
    with pytest.raises(ParameterError, match="contact_distance"):
        fitter_factory(contact_distance=0.05)


def test_openxr26_is_converted(frames, fitter_factory):
    xr = np.full((26, 3), 0.5)
    xr[OPENXR26_TO_MEDIAPIPE21] = frames[50]
    np.testing.assert_array_equal(to_mediapipe21(xr, OPENXR26), frames[50])
    a = fitter_factory(layout=OPENXR26).fit(xr)
    b = fitter_factory().fit(frames[50])
    np.testing.assert_allclose(a.q, b.q)
    with pytest.raises(MessageError, match="point_count"):
        fitter_factory(layout=OPENXR26).fit(frames[50])


# --- files -----------------------------------------------------------------------------------------------------


def test_keypoint_files(tmp_path, frames):
    npy = tmp_path / "k.npy"
    np.save(npy, frames[:10])
    with pytest.raises(KeypointFileError, match="input rate"):
        load_keypoints(npy)
    rec = load_keypoints(npy, 50.0)
    assert rec.rate_hz == 50.0 and rec.times[1] == pytest.approx(0.02) and rec.detected.all()
    npz = tmp_path / "k.npz"
    np.savez(npz, keypoints=frames[:10], timestamps=np.arange(10) * 0.04 + 7.0)
    rec = load_keypoints(npz, 99.0)  # timestamps win over a given rate
    assert rec.times[0] == 0.0 and rec.rate_hz == pytest.approx(25.0)
    rec = load_keypoints(KEYPOINTS)
    assert rec.rate_hz == 30.0 and rec.points.shape == (621, 21, 3)


@pytest.mark.parametrize(
    "content, match",
    [
        ({"other": np.zeros((3, 21, 3))}, "expected an array named"),
        ({"keypoints": np.zeros((3, 20, 3)), "fps": 30.0}, r"expected \(T, 21, 3\)"),
        ({"keypoints": np.zeros((3, 21, 3)), "timestamps": np.array([0.0, 0.2, 0.1])}, "increasing"),
        ({"keypoints": np.zeros((3, 21, 3)), "fps": -1.0}, "fps"),
        ({"keypoints": np.zeros((3, 21, 3)), "fps": 30.0, "detected": np.ones(2)}, "detected"),
    ],
)
def test_bad_keypoint_files(tmp_path, content, match):
    path = tmp_path / "bad.npz"
    np.savez(path, **content)
    with pytest.raises(KeypointFileError, match=match):
        load_keypoints(path)


def test_unreadable_keypoint_files(tmp_path):
    with pytest.raises(KeypointFileError, match="no such keypoint file"):
        load_keypoints(tmp_path / "missing.npz")
    txt = tmp_path / "k.csv"
    txt.write_text("1,2,3")
    with pytest.raises(KeypointFileError, match=r"\.npy or \.npz"):
        load_keypoints(txt)
    broken = tmp_path / "broken.npz"
    broken.write_bytes(b"not a zip")
    with pytest.raises(KeypointFileError, match=r"not a \.npz archive"):
        load_keypoints(broken)
    torn = tmp_path / "torn.npz"
    torn.write_bytes(b"PK\x03\x04 and then nothing")
    with pytest.raises(KeypointFileError, match="not a readable numpy file"):
        load_keypoints(torn)


# --- video -----------------------------------------------------------------------------------------------------


def test_missing_hand_model_says_where_to_get_it(tmp_path, monkeypatch):
    from shared.models.human.video import VideoInputError, resolve_model_path

    with pytest.raises(VideoInputError, match=r"hand_landmarker\.task.*--hand-model"):
        resolve_model_path(tmp_path / "nope.task")
    monkeypatch.setenv("HANDMAP_HAND_MODEL", str(tmp_path / "also-nope.task"))
    with pytest.raises(VideoInputError, match=r"HANDMAP_HAND_MODEL"):
        resolve_model_path()
    monkeypatch.delenv("HANDMAP_HAND_MODEL")
    monkeypatch.setenv("HANDMAP_CACHE_DIR", str(tmp_path))
    with pytest.raises(VideoInputError, match="user cache"):
        resolve_model_path()
    model = tmp_path / "models" / "hand_landmarker.task"
    model.parent.mkdir()
    model.write_bytes(b"x")
    assert resolve_model_path() == model


def test_real_video_frames_fit():
    pytest.importorskip("mediapipe")
    from shared.models.human.video import video_keypoints

    frames = list(video_keypoints(str(DATA / "human_hand_video.mp4"), DATA / "hand_landmarker.task", max_frames=5))
    assert len(frames) == 5 and all(f.hand is not None for f in frames)
    assert {f.hand.side for f in frames} == {"right"}  # a right hand, non-mirrored video
    legacy = np.load(KEYPOINTS)["world_landmarks_m"][:5]
    assert np.median(np.linalg.norm(np.array([f.hand.points for f in frames]) - legacy, axis=2)) < 0.005
    fitter = KeypointFitter()
    for f in frames:
        result = fitter.fit(f.hand.points, f.t)
        assert np.isfinite(result.q).all()


# --- inputs checked before a graph starts ----------------------------------------------------------------------


def test_a_dead_camera_fails_the_check(tmp_path):
    """This machine has no camera 7 (nor any): the check says OpenCV cannot open it, before any service starts."""
    pytest.importorskip("mediapipe")
    from shared.models.human.input_sources import InputError, check_input, parse_input

    with pytest.raises(InputError, match=r"--input camera:7: OpenCV cannot open it"):
        check_input(parse_input("camera:7"), hand_model=str(DATA / "hand_landmarker.task"))
    not_a_video = tmp_path / "clip.mp4"
    not_a_video.write_text("not a video\n")
    with pytest.raises(InputError, match=r"clip\.mp4: OpenCV cannot open it \(not a video"):
        check_input(parse_input(str(not_a_video)), hand_model=str(DATA / "hand_landmarker.task"))


def test_a_file_without_one_usable_frame_fails_the_check(tmp_path, frames):
    """All NaN, all zeros, or marked undetected: no frame would reach the fit, and the error says what they are."""
    from shared.models.human.input_sources import InputError, check_input, parse_input

    nan = tmp_path / "nan.npy"
    np.save(nan, np.full((30, 21, 3), np.nan))
    with pytest.raises(InputError, match=r"no usable frame: of its 30 frames, 30 nonfinite \(the first: keypoint"):
        check_input(parse_input(str(nan)), rate_hz=30.0)
    mixed = tmp_path / "mixed.npz"
    np.savez(mixed, keypoints=np.zeros((4, 21, 3)), fps=30.0, detected=np.array([True, True, False, False]))
    with pytest.raises(InputError, match=r"of its 4 frames, 2 all_zero .*, 2 not detected"):
        check_input(parse_input(str(mixed)))
    one_good = tmp_path / "one_good.npz"
    points = np.full((5, 21, 3), np.nan)
    points[3] = frames[0]
    np.savez(one_good, keypoints=points, fps=30.0)
    check_input(parse_input(str(one_good)))  # the source rejects the four others as they come


def test_quiet_watch_warns_every_few_seconds_of_silence():
    """On a fake clock: a warning at each 5 s of silence, none while frames come, the silence counted from the
    last frame."""
    from shared.models.human.input_sources import QuietWatch

    watch = QuietWatch(now=0.0, every_s=5.0)
    assert [watch.update(0, t) for t in (1.0, 4.9)] == [None, None]
    assert watch.update(0, 5.0) == pytest.approx(5.0)
    assert watch.update(0, 9.0) is None and watch.update(0, 10.0) == pytest.approx(10.0)
    assert watch.update(3, 11.0) is None  # frames came
    assert watch.update(3, 15.9) is None and watch.update(3, 16.0) == pytest.approx(5.0)
