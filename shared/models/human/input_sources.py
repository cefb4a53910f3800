"""Where a source's hand keypoints come from: `--input FILE.npy|FILE.npz|VIDEO|camera:N|zenoh`, checked up front.

`parse_input` names the kind; `check_input` fails early with an error that says what to do (a missing file, no
mediapipe installed, no hand model); `open_input` gives a frame source for the file, video and camera kinds
(`zenoh` has none: any process publishes `HandKeypoints` on `ph/keypoints`). A frame source yields frames in
order with their time [s] from the input's start, and `detect` turns one into keypoints: for files a lookup,
for video MediaPipe. The two steps are apart so that a real-time caller can pace between them (a video frame is
released at its presentation time, then tracked). No clock and no transport here.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple, Protocol, cast

import numpy as np

from shared.core.errors import HandmapError
from shared.models.human.keypoint_files import load_keypoints

KEYPOINT_SUFFIXES = (".npy", ".npz")
KINDS = ("file", "video", "camera", "zenoh")
# Input kinds whose keypoints are raw tracker output: the One-Euro filter is on for them unless told otherwise.
FILTERED_BY_DEFAULT = ("video", "camera")
VIDEO_EXTRA = 'pip install -e ".[video]"'


class InputError(HandmapError):
    """An `--input` that cannot be used, with what to do about it."""


class InputSpec(NamedTuple):
    kind: str  # one of KINDS
    path: str  # the file's path, "camera:N", or "" for zenoh

    @property
    def filtered_by_default(self) -> bool:
        return self.kind in FILTERED_BY_DEFAULT


class Frame(NamedTuple):
    t: float  # [s] from the input's start (file time, video position, camera time since open)
    payload: object  # what `detect` needs: a (21, 3) array or None for files, an RGB image for video


class Detection(NamedTuple):
    points: np.ndarray | None  # (21, 3) [m] mediapipe21, or None: no hand in this frame
    detect_ms: float  # [ms] time the tracker took (0 for files)


class FrameSource(Protocol):
    kind: str
    rate_hz: float  # [Hz] nominal frame rate

    @property
    def duration_s(self) -> float | None:
        """[s] how long the input plays, None for a camera (read-only: a file's is a float, a camera's None)."""
        ...

    def frames(self) -> Iterator[Frame]: ...

    def detect(self, frame: Frame) -> Detection: ...

    def close(self) -> None: ...


def parse_input(value: str) -> InputSpec:
    """The kind of an `--input` value: `zenoh`, `camera:N`, a `.npy`/`.npz` keypoint file, else a video file."""
    if not value:
        raise InputError("--input is empty: expected FILE.npy, FILE.npz, VIDEO.mp4, camera:N or zenoh")
    if value == "zenoh":
        return InputSpec("zenoh", "")
    if value.startswith("camera:"):
        if not value.split(":", 1)[1].isdigit():
            raise InputError(f"--input {value!r}: expected camera:N with N a device number, e.g. camera:0")
        return InputSpec("camera", value)
    if Path(value).suffix.lower() in KEYPOINT_SUFFIXES:
        return InputSpec("file", value)
    return InputSpec("video", value)


def check_input(spec: InputSpec, rate_hz: float | None = None, hand_model: str | None = None) -> None:
    """Raise `InputError` now for what would fail later: a missing or unreadable file, a file without a rate,
    mediapipe missing (which extra to install), no hand model (where to get one)."""
    if spec.kind == "zenoh":
        return
    if spec.kind == "file":
        try:
            load_keypoints(spec.path, rate_hz)
        except HandmapError as exc:
            raise InputError(f"--input {exc}") from None
        return
    if spec.kind == "video" and not Path(spec.path).is_file():
        raise InputError(f"--input {spec.path}: no such video file (or use FILE.npy/.npz, camera:N, zenoh)")
    try:
        import mediapipe  # noqa: F401
    except ImportError:
        raise InputError(f"--input {spec.path} needs mediapipe for video and camera input: {VIDEO_EXTRA}") from None
    from shared.models.human.video import VideoInputError, resolve_model_path

    try:
        resolve_model_path(hand_model)
    except VideoInputError as exc:
        raise InputError(str(exc)) from None


class FileInput:
    """A keypoint file's frames at its own times (`fps`, `timestamps` or the given rate)."""

    kind = "file"

    def __init__(self, path: str, rate_hz: float | None = None):
        self.recording = load_keypoints(path, rate_hz)
        self.rate_hz = self.recording.rate_hz
        times = self.recording.times
        self.duration_s = float(times[-1]) + 1.0 / self.rate_hz

    def frames(self) -> Iterator[Frame]:
        rec = self.recording
        for points, t, detected in zip(rec.points, rec.times.tolist(), rec.detected.tolist()):
            yield Frame(t, points if detected else None)

    def detect(self, frame: Frame) -> Detection:
        return Detection(cast("np.ndarray | None", frame.payload), 0.0)  # (this source's frames: points or None)

    def close(self) -> None:
        pass


class VideoInput:
    """A video file or camera through MediaPipe's HandLandmarker (world landmarks), decoded as it plays."""

    def __init__(self, spec: InputSpec, hand_model: str | None = None):
        from shared.models.human.video import HandTracker

        self.kind, self.source = spec.kind, spec.path
        self.rate_hz, self.duration_s = video_rate_and_duration(spec.path) if spec.kind == "video" else (30.0, None)
        self.tracker = HandTracker(hand_model)

    def frames(self) -> Iterator[Frame]:
        from shared.models.human.video import open_frames

        for rgb, t in open_frames(self.source):
            yield Frame(t, rgb)

    def detect(self, frame: Frame) -> Detection:
        import time

        start = time.perf_counter()
        hand = self.tracker.detect(cast(np.ndarray, frame.payload), frame.t)  # (this source's frames: RGB images)
        return Detection(None if hand is None else hand.points, (time.perf_counter() - start) * 1e3)

    def close(self) -> None:
        self.tracker.close()


def video_rate_and_duration(path: str) -> tuple[float, float | None]:
    """A video file's frame rate [Hz] and duration [s] from its container (None when it does not say)."""
    import cv2

    capture = cv2.VideoCapture(path)
    try:
        fps = capture.get(cv2.CAP_PROP_FPS)
        count = capture.get(cv2.CAP_PROP_FRAME_COUNT)
    finally:
        capture.release()
    fps = fps if math.isfinite(fps) and fps > 0 else 30.0
    return fps, (count / fps if math.isfinite(count) and count > 0 else None)


def open_input(spec: InputSpec, rate_hz: float | None = None, hand_model: str | None = None) -> FrameSource:
    """The frame source of a file, video or camera input (checked with `check_input` first)."""
    check_input(spec, rate_hz, hand_model)
    if spec.kind == "file":
        return FileInput(spec.path, rate_hz)
    if spec.kind in ("video", "camera"):
        return VideoInput(spec, hand_model)
    raise InputError(f"--input {spec.kind}: keypoints come from other processes on ph/keypoints, no frame source")


def input_rate(spec: InputSpec, rate_hz: float | None = None) -> float | None:
    """The frame rate [Hz] a file or video input plays at; None for a camera or zenoh (not known up front)."""
    if spec.kind == "file":
        return FileInput(spec.path, rate_hz).rate_hz
    if spec.kind == "video":
        return video_rate_and_duration(spec.path)[0]
    return None


def input_duration(spec: InputSpec, rate_hz: float | None = None) -> float | None:
    """How long a file or video input plays [s]; None for a camera or zenoh (they play until stopped)."""
    if spec.kind == "file":
        return FileInput(spec.path, rate_hz).duration_s
    if spec.kind == "video":
        return video_rate_and_duration(spec.path)[1]
    return None
