"""`--input` parsed and checked up front: each kind named, and what cannot work said before anything starts (a
missing file, no mediapipe and which extra brings it, no hand model and where to get one)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from shared.models.human.input_sources import InputError, check_input, input_duration, input_rate, parse_input

HUMAN = Path(__file__).resolve().parent / "data" / "human"


@pytest.mark.parametrize(
    ("value", "kind"),
    [("zenoh", "zenoh"), ("camera:0", "camera"), ("a.npz", "file"), ("b.NPY", "file"), ("c.mp4", "video")],
)
def test_each_kind_is_named(value: str, kind: str) -> None:
    assert parse_input(value).kind == kind


def test_a_keypoint_file_plays_at_its_rate_for_its_length() -> None:
    spec = parse_input(str(HUMAN / "keypoints_mediapipe.npz"))
    check_input(spec)
    assert input_rate(spec) == 30.0 and input_duration(spec) == pytest.approx(621 / 30)


@pytest.mark.parametrize(
    ("value", "message"),
    [("camera:x", "camera:N"), ("/no/such.npz", "no such keypoint file"), ("/no/such.mp4", "no such video file")],
)
def test_what_cannot_work_is_said_up_front(value: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        check_input(parse_input(value))


def test_video_without_mediapipe_names_the_extra(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "mediapipe", None)  # import mediapipe now raises ImportError
    with pytest.raises(InputError, match=r'pip install -e "\.\[video\]"'):
        check_input(parse_input(str(HUMAN / "human_hand_video.mp4")))


def test_video_without_a_model_says_where_to_get_one(tmp_path: Path) -> None:
    pytest.importorskip("mediapipe")
    with pytest.raises(InputError, match=r"hand_landmarker\.task.*--hand-model.*never downloads"):
        check_input(parse_input(str(HUMAN / "human_hand_video.mp4")), hand_model=str(tmp_path / "none.task"))
    check_input(parse_input(str(HUMAN / "human_hand_video.mp4")), hand_model=str(HUMAN / "hand_landmarker.task"))


def test_run_and_up_take_one_input_per_side_and_pass_one_value_on(tmp_path: Path, monkeypatch) -> None:
    """`--input left=A --input right=B` (relative paths) becomes one source value of absolute paths; the source
    reads it back as the same two files."""
    import argparse

    import numpy as np

    from shared.apps.cli.input_options import add_input_options, check_input_options, input_settings

    with np.load(HUMAN / "keypoints_mediapipe.npz") as z:
        points = z["world_landmarks_m"][:10]
    np.savez(tmp_path / "a.npz", keypoints=points * [-1.0, 1.0, 1.0], fps=30.0)  # a left hand: the right mirrored
    np.savez(tmp_path / "b.npz", keypoints=points, fps=30.0)
    monkeypatch.chdir(tmp_path)
    parser = argparse.ArgumentParser()
    add_input_options(parser)
    args = parser.parse_args(["--input", "left=a.npz", "--input", "right=b.npz"])
    spec = check_input_options(args)
    assert args.input == f"left={tmp_path / 'a.npz'};right={tmp_path / 'b.npz'}"
    assert input_settings(args)["HANDMAP_INPUT"] == args.input
    assert spec.files == {"left": str(tmp_path / "a.npz"), "right": str(tmp_path / "b.npz")}
    assert input_rate(spec) == 30.0 and input_duration(spec) == pytest.approx(10 / 30)
    args = parser.parse_args(["--input", "a.npz", "--input", "b.npz"])
    with pytest.raises(InputError, match=r"--input given 2 times .*--input left=A\.npz --input right=B\.npz"):
        check_input_options(args)
    args = parser.parse_args(["--input", "b.npz"])  # one hand, as before
    assert check_input_options(args).files == {None: str(tmp_path / "b.npz")} and args.input == str(tmp_path / "b.npz")
