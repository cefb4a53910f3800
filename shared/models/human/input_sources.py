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
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple, Protocol, cast

import numpy as np

from shared.core.errors import HandmapError, MessageError
from shared.models.human.keypoint_checks import check_bones, check_points
from shared.models.human.keypoint_files import KeypointRecording, load_keypoints

KEYPOINT_SUFFIXES = (".npy", ".npz")
KINDS = ("file", "video", "camera", "zenoh")
# Input kinds whose keypoints are raw tracker output: the One-Euro filter is on for them unless told otherwise.
FILTERED_BY_DEFAULT = ("video", "camera")
VIDEO_EXTRA = 'pip install -e ".[video]"'
QUIET_WARNING_S = 5.0  # [s] a zenoh input that has received nothing for this long says so, and again as often


class InputError(HandmapError):
    """An `--input` that cannot be used, with what to do about it."""


class InputSpec(NamedTuple):
    kind: str  # one of KINDS
    path: str  # the file's path, "camera:N", or "" for zenoh

    @property
    def filtered_by_default(self) -> bool:
        return self.kind in FILTERED_BY_DEFAULT

    @property
    def label(self) -> str:
        """What drove a keypoint session, for its run.json and `sessions list`: "input video clip.mp4", "input
        file keypoints.npz", "input camera:0", "input zenoh"."""
        if self.kind in ("file", "video"):
            return f"input {self.kind} {Path(self.path).name}"
        return f"input {self.path or self.kind}"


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
    """Raise `InputError` now for what would fail later: a missing or unreadable file, a file without a rate, a
    file without one usable frame, mediapipe missing (which extra to install), no hand model (where to get one),
    a video or camera OpenCV cannot open."""
    if spec.kind == "zenoh":
        return
    if spec.kind == "file":
        try:
            recording = load_keypoints(spec.path, rate_hz)
        except HandmapError as exc:
            raise InputError(f"--input {exc}") from None
        check_usable(recording)
        return
    if spec.kind == "video" and not Path(spec.path).is_file():
        raise InputError(f"--input {spec.path}: no such video file (or use FILE.npy/.npz, camera:N, zenoh)")
    try:
        import mediapipe  # noqa: F401
    except ImportError:
        raise InputError(f"--input {spec.path} needs mediapipe for video and camera input: {VIDEO_EXTRA}") from None
    from shared.models.human.video import VideoInputError, check_capture, resolve_model_path

    try:
        resolve_model_path(hand_model)
        check_capture(spec.path)
    except VideoInputError as exc:
        raise InputError(f"--input {exc}") from None


def check_usable(recording: KeypointRecording) -> None:
    """`InputError` when not one frame of a keypoint file would reach the fit, with what its frames are instead
    (the same checks the source applies to each frame: `check_points`, `check_bones`)."""
    reasons: Counter[str] = Counter()
    first: dict[str, str] = {}
    for points, detected in zip(recording.points, recording.detected.tolist()):
        if not detected:
            reasons["not detected"] += 1
            continue
        try:
            check_bones(check_points(points))
        except MessageError as exc:
            reasons[exc.reason] += 1
            first.setdefault(exc.reason, str(exc).removeprefix(f"{exc.reason}: "))
            continue
        return  # one usable frame is enough: the source counts and rejects the others as they come
    n = len(recording.points)
    why = ", ".join(
        f"{count} {reason}" + (f" (the first: {first[reason]})" if reason in first else "")
        for reason, count in reasons.most_common()
    )
    raise InputError(f"--input {recording.source}: no usable frame: of its {n} frames, {why}")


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


class QuietWatch:
    """When to say that an outside input is silent: `update(frames, now)` with the frames received so far and the
    time [s] (any monotonic clock) gives the silence [s] to warn of, every `every_s` of silence, else None. The
    source service logs it, `handmap run` prints it: one rule for both."""

    def __init__(self, now: float, every_s: float = QUIET_WARNING_S):
        self.every_s = every_s
        self.frames = 0
        self.silent_since = self.warned_at = now

    def update(self, frames: int, now: float) -> float | None:
        if frames != self.frames:
            self.frames, self.silent_since, self.warned_at = frames, now, now
            return None
        if now - self.warned_at < self.every_s:
            return None
        self.warned_at = now
        return now - self.silent_since
