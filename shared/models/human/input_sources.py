"""Where a source's hand keypoints come from: `--input FILE.npy|FILE.npz|VIDEO|camera:N|zenoh`, or one keypoint
file per hand (`left=A.npz;right=B.npz`, what `--input left=A.npz --input right=B.npz` passes on), checked up front.

`parse_input` names the kind; `check_input` fails early with an error that says what to do (a missing file, no
mediapipe installed, no hand model); `open_input` gives a frame source for the file, video and camera kinds
(`zenoh` has none: any process publishes `HandKeypoints` on `ph/keypoints` and `ph/left/keypoints`). A frame
source yields frames in order with their time [s] from the input's start, and `detect` turns one into each
hand's keypoints, by the person's side: for files a lookup, for video MediaPipe (one hand, or two with their
sides by `video.assign_sides`). The two steps are apart so that a real-time caller can pace between them (a
video frame is released at its presentation time, then tracked). No clock and no transport here.

The hands a source is opened for (`hands`, the person's sides, one or both): a one-hand file or video gives its
one hand as the one asked for (its side is the caller's, `--input-side`); a two-hand file, per-side files or a
two-hand video give each hand asked for from its own side, and a hand asked for that the input does not have is
an `InputError`.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple, Protocol, cast

import numpy as np

from shared.core.errors import HandmapError, MessageError
from shared.core.sides import SIDES
from shared.models.human.keypoint_checks import check_bones, check_points
from shared.models.human.keypoint_files import HandsRecording, KeypointRecording, load_hands

KEYPOINT_SUFFIXES = (".npy", ".npz")
KINDS = ("file", "video", "camera", "zenoh")
# Input kinds whose keypoints are raw tracker output: the One-Euro filter is on for them unless told otherwise.
FILTERED_BY_DEFAULT = ("video", "camera")
VIDEO_EXTRA = 'pip install -e ".[video]"'
QUIET_WARNING_S = 5.0  # [s] a zenoh input that has received nothing for this long says so, and again as often
PER_SIDE_SEPARATOR = ";"  # between the per-side files of one `--input` value: left=A.npz;right=B.npz


class InputError(HandmapError):
    """An `--input` that cannot be used, with what to do about it."""


class InputSpec(NamedTuple):
    kind: str  # one of KINDS
    path: str  # the file's path, "camera:N", "" for zenoh; per-side files: left=A.npz;right=B.npz

    @property
    def filtered_by_default(self) -> bool:
        return self.kind in FILTERED_BY_DEFAULT

    @property
    def files(self) -> dict[str | None, str]:
        """A file input's files by the person's side they hold: {None: path} for one file (one hand or both)."""
        if self.kind != "file":
            return {}
        if PER_SIDE_SEPARATOR not in self.path and not _side_prefix(self.path):
            return {None: self.path}
        pairs = (item.split("=", 1) for item in self.path.split(PER_SIDE_SEPARATOR))  # (checked by parse_input)
        return {side: path for side, path in pairs}

    @property
    def label(self) -> str:
        """What drove a keypoint session, for its run.json and `sessions list`: "input video clip.mp4", "input
        file keypoints.npz", "input files left=a.npz right=b.npz", "input camera:0", "input zenoh"."""
        files = self.files
        if None not in files and files:
            return "input files " + " ".join(f"{side}={Path(path).name}" for side, path in files.items())
        if self.kind in ("file", "video"):
            return f"input {self.kind} {Path(self.path).name}"
        return f"input {self.path or self.kind}"


class Frame(NamedTuple):
    t: float  # [s] from the input's start (file time, video position, camera time since open)
    payload: object  # what `detect` needs: a (21, 3) array or None for files, an RGB image for video


class Detection(NamedTuple):
    """A frame's hands by the person's side: (21, 3) [m] mediapipe21 points, or None for a hand the frame does
    not show. A side missing from `hands` has no frame at this time (per-side files at their own times)."""

    hands: dict[str, np.ndarray | None]
    detect_ms: float  # [ms] time the tracker took (0 for files)
    relabelled: int = 0  # tracker labels the hands' shape overrode (`video.assign_sides`)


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


def _side_prefix(value: str) -> str | None:
    """The side of a `SIDE=PATH` value, None for a value without one (or a path that exists as written)."""
    side, sep, _ = value.partition("=")
    return side if sep and side in SIDES and not Path(value).exists() else None


def join_inputs(values: list[str]) -> str:
    """One `--input` value of the values of repeated `--input` options: the value itself, or per-side files
    joined (`left=A.npz;right=B.npz`); `InputError` for several values that are not each `SIDE=FILE`."""
    if len(values) == 1:
        return values[0]
    if not all(_side_prefix(value) for value in values):
        raise InputError(
            f"--input given {len(values)} times ({', '.join(values)}): expected one input, or one keypoint file "
            "per hand: --input left=A.npz --input right=B.npz"
        )
    return PER_SIDE_SEPARATOR.join(values)


def parse_input(value: str) -> InputSpec:
    """The kind of an `--input` value: `zenoh`, `camera:N`, a `.npy`/`.npz` keypoint file, per-side keypoint
    files (`left=A.npz;right=B.npz`, or one of them), else a video file."""
    if not value:
        raise InputError("--input is empty: expected FILE.npy, FILE.npz, VIDEO.mp4, camera:N or zenoh")
    items = value.split(PER_SIDE_SEPARATOR)
    if len(items) > 1 or _side_prefix(value):
        sides = [_side_prefix(item) for item in items]
        for item, side in zip(items, sides):
            path = item.partition("=")[2]
            if side is None:
                raise InputError(f"--input {item!r}: expected SIDE=FILE.npz (left= or right=) beside {value!r}")
            if Path(path).suffix.lower() not in KEYPOINT_SUFFIXES:
                raise InputError(f"--input {item}: one input per side is for keypoint files (.npy, .npz)")
        if len(set(sides)) != len(sides):
            raise InputError(f"--input {value}: a side named twice; one file per side")
        return InputSpec("file", value)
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
        for side, path in spec.files.items():
            try:
                hands = load_hands(path, rate_hz)
            except HandmapError as exc:
                raise InputError(f"--input {exc}") from None
            if side is not None:
                _one_hand(hands, side, path)
            for index in range(hands.points.shape[1]):
                check_usable(hands.hand(index), hands.sides[index] if hands.sides else side)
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


def check_usable(recording: KeypointRecording, side: str | None = None) -> None:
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
    hand = f" of the {side} hand" if side else ""
    raise InputError(f"--input {recording.source}: no usable frame{hand}: of its {n} frames, {why}")


class FileInput:
    """Keypoint files' frames at their own times (`fps`, `timestamps` or the given rate), each hand asked for
    (`hands`, the person's sides) from its file: one file of one hand or both, or a file per side (their frames
    merged in time; frames of both at one time are one frame)."""

    kind = "file"

    def __init__(self, spec: InputSpec, rate_hz: float | None = None, hands: tuple[str, ...] = ("right",)):
        self.tracks: list[tuple[str, KeypointRecording]] = []  # (the person's side, that hand's recording)
        files = spec.files
        for side in hands:
            if side in files:
                self.tracks.append((side, _one_hand(load_hands(files[side], rate_hz), side, files[side])))
            elif None in files:
                self.tracks.append((side, _hand_of(load_hands(files[None], rate_hz), side, hands, files[None])))
            else:
                given = ", ".join(f"{s}=" for s in files)
                raise InputError(f"--input {spec.path}: no keypoints of the {side} hand (files given: {given})")
        if unused := sorted(side for side in files if side is not None and side not in hands):
            raise InputError(
                f"--input {spec.path}: the {', '.join(unused)} hand's file is not used: this source fits the "
                f"{', '.join(hands)} hand (--sides, --input-side)"
            )
        self.rate_hz = max(rec.rate_hz for _, rec in self.tracks)
        self.duration_s = max(float(rec.times[-1]) + 1.0 / rec.rate_hz for _, rec in self.tracks)

    def frames(self) -> Iterator[Frame]:
        """Frames in time order, each a {side: points or None} of the hands with a frame at that time."""
        events = sorted((t, k, i) for k, (_, rec) in enumerate(self.tracks) for i, t in enumerate(rec.times.tolist()))
        pending: dict[str, np.ndarray | None] = {}
        current = None
        for t, k, i in events:
            if current is not None and t != current:
                yield Frame(current, pending)
                pending = {}
            current = t
            side, rec = self.tracks[k]
            pending[side] = rec.points[i] if rec.detected[i] else None
        if current is not None:
            yield Frame(current, pending)

    def detect(self, frame: Frame) -> Detection:
        return Detection(cast("dict[str, np.ndarray | None]", frame.payload), 0.0)  # (this source's: points)

    def close(self) -> None:
        pass


def _one_hand(hands: HandsRecording, side: str, path: str) -> KeypointRecording:
    """The one hand of a per-side file (unnamed, or named `side`)."""
    if hands.sides and (len(hands.sides) > 1 or hands.sides[0] != side):
        raise InputError(f"--input {side}={path}: the file holds the hands {', '.join(hands.sides)}, not {side} alone")
    return hands.hand(0)


def _hand_of(hands: HandsRecording, side: str, wanted: tuple[str, ...], path: str) -> KeypointRecording:
    """The `side` hand of one file: a one-hand file's hand when one hand is asked for, else the file's named one."""
    if not hands.sides:
        if len(wanted) > 1:
            raise InputError(
                f"--input {path}: one hand's keypoints (T, 21, 3), and this source fits both: give a two-hand file "
                "(points (T, 2, 21, 3), sides=['left', 'right']) or one file per side (--input left=A --input right=B)"
            )
        return hands.hand(0)
    if side not in hands.sides:
        raise InputError(f"--input {path}: holds the {', '.join(hands.sides)} hand (sides), not the {side}")
    return hands.hand(hands.sides.index(side))


class VideoInput:
    """A video file or camera through MediaPipe's HandLandmarker (world landmarks), decoded as it plays."""

    def __init__(self, spec: InputSpec, hand_model: str | None = None, hands: tuple[str, ...] = ("right",)):
        from shared.models.human.video import HandTracker

        self.kind, self.source, self.hands = spec.kind, spec.path, hands
        self.rate_hz, self.duration_s = video_rate_and_duration(spec.path) if spec.kind == "video" else (30.0, None)
        self.tracker = HandTracker(hand_model, num_hands=len(hands))

    def frames(self) -> Iterator[Frame]:
        from shared.models.human.video import open_frames

        for rgb, t in open_frames(self.source):
            yield Frame(t, rgb)

    def detect(self, frame: Frame) -> Detection:
        import time

        from shared.models.human.video import assign_sides

        start = time.perf_counter()
        rgb = cast(np.ndarray, frame.payload)  # (this source's frames: RGB images)
        if len(self.hands) == 1:  # one hand: the most confident, as the caller's side (its label is not needed)
            hand = self.tracker.detect(rgb, frame.t)
            points = None if hand is None else hand.points
            return Detection({self.hands[0]: points}, (time.perf_counter() - start) * 1e3)
        by_side, relabelled = assign_sides(self.tracker.detect_hands(rgb, frame.t))
        ms = (time.perf_counter() - start) * 1e3
        hands = {side: by_side[side].points if side in by_side else None for side in self.hands}
        return Detection(hands, ms, relabelled)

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


def open_input(
    spec: InputSpec, rate_hz: float | None = None, hand_model: str | None = None, hands: tuple[str, ...] = ("right",)
) -> FrameSource:
    """The frame source of a file, video or camera input (checked with `check_input` first) for the person's
    `hands` (one side or both)."""
    check_input(spec, rate_hz, hand_model)
    if spec.kind == "file":
        return FileInput(spec, rate_hz, hands)
    if spec.kind in ("video", "camera"):
        return VideoInput(spec, hand_model, hands)
    raise InputError(f"--input {spec.kind}: keypoints come from other processes on ph/keypoints, no frame source")


def input_rate(spec: InputSpec, rate_hz: float | None = None) -> float | None:
    """The frame rate [Hz] a file or video input plays at; None for a camera or zenoh (not known up front)."""
    if spec.kind == "file":
        return max(load_hands(path, rate_hz).rate_hz for path in spec.files.values())
    if spec.kind == "video":
        return video_rate_and_duration(spec.path)[0]
    return None


def input_duration(spec: InputSpec, rate_hz: float | None = None) -> float | None:
    """How long a file or video input plays [s]; None for a camera or zenoh (they play until stopped)."""
    if spec.kind == "file":
        durations = []
        for path in spec.files.values():
            hands = load_hands(path, rate_hz)
            durations.append(float(hands.times[-1]) + 1.0 / hands.rate_hz)
        return max(durations)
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
