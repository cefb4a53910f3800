"""Hand keypoints from a video file or a camera, by MediaPipe's `HandLandmarker` (Tasks API), in VIDEO mode.

Optional: `pip install "handmap[video]"` brings `mediapipe` (which depends on `opencv-contrib-python`, used here
to decode video and read cameras). Both are imported only when a tracker or a frame source is made, so the rest of
`shared.models.human` works without them.

The model bundle (`hand_landmarker.task`) is never downloaded at run time. It is looked for at the path given,
else `$HANDMAP_HAND_MODEL`, else `<user cache>/models/hand_landmarker.task` (`shared.core.cache.cache_dir`).

Handedness: the Tasks API documents its labels as the subject's hands for non-mirrored images, and mediapipe
1.4.0 labels the right hand of the project's test video (non-mirrored) "Right". (The legacy `mp.solutions.hands`
0.10.21 labelled the same hand "Left", as for a mirrored selfie: tests/data/human/README.md.) So labels are taken
as they come for video files and raw camera frames, and swapped with `mirrored_input=True` for images that are
already mirrored. A source that knows the side (`--input-side`) should prefer it. The world landmarks are the
real hand's geometry either way ([m], camera-aligned axes, origin near the hand's centre).

Two hands (`num_hands=2`): the labels are documented as the subject's hands for non-mirrored images, but they
are reported swapped in some versions and views (google-ai-edge/mediapipe#4803; the legacy solution above), and a
tracker can flip one hand's label between frames. So `assign_sides` checks each label against the hand's shape
(`keypoint_checks.geometric_side`: fingers flex towards the palm, a mirror image is no rotation of a hand) and
takes the shape's side where it is clear, the label where the hand is too flat to tell; two hands never get the
same side. Measured on the test video beside its mirror image (mediapipe 1.5.0): labels and shape agree on every
hand, the shape clear by 19–40 mm (its threshold 6 mm).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from shared.core.cache import cache_dir
from shared.core.errors import HandmapError
from shared.core.sides import other_side
from shared.models.human.keypoint_checks import geometric_side

MODEL_ENV = "HANDMAP_HAND_MODEL"
MODEL_NAME = "hand_landmarker.task"
MODEL_URL = "https://storage.googleapis.com/mediapipe-models/hand_landmarker/hand_landmarker/float16/latest/hand_landmarker.task"


class VideoInputError(HandmapError):
    """A video source or hand model that cannot be used: missing file, camera that does not open, no mediapipe."""


class TrackedHand(NamedTuple):
    points: np.ndarray  # (21, 3) [m] mediapipe21 world landmarks
    image_points: np.ndarray  # (21, 3) normalized image x, y and relative depth
    side: str  # "left" | "right", the person's hand (see the module docstring)
    score: float  # handedness confidence [0, 1]


class VideoFrame(NamedTuple):
    t: float  # [s] frame time: video position, or monotonic time since the camera opened
    hand: TrackedHand | None  # None: no hand detected
    detect_ms: float  # [ms] time MediaPipe took on this frame


def default_model_path() -> Path:
    """`<user cache>/models/hand_landmarker.task`."""
    return cache_dir() / "models" / MODEL_NAME


def resolve_model_path(path: str | Path | None = None) -> Path:
    """The hand model to load: `path`, else `$HANDMAP_HAND_MODEL`, else the user cache; `VideoInputError` if absent."""
    if path is not None:
        where, origin = Path(path), "--hand-model"
    elif os.environ.get(MODEL_ENV):
        where, origin = Path(os.environ[MODEL_ENV]), f"${MODEL_ENV}"
    else:
        where, origin = default_model_path(), "the user cache"
    if not where.is_file():
        raise VideoInputError(
            f"no MediaPipe hand model at {where} (from {origin}). Download MediaPipe's {MODEL_NAME} once, e.g. "
            f"from {MODEL_URL}, and give its path with --hand-model, set {MODEL_ENV}, or save it as "
            f"{default_model_path()}; handmap never downloads it itself"
        )
    return where


def _mediapipe():
    try:
        import mediapipe as mp
        from mediapipe.tasks.python import BaseOptions, vision
    except ImportError as exc:
        raise VideoInputError(
            f"video input needs mediapipe ({exc}): pip install 'handmap[video]' (or pip install mediapipe)"
        ) from None
    return mp, BaseOptions, vision


class HandTracker:
    """MediaPipe `HandLandmarker` in VIDEO mode on RGB frames: `detect` the most confident hand, `detect_hands`
    up to `num_hands`."""

    def __init__(
        self,
        model: str | Path | None = None,
        *,
        num_hands: int = 1,
        mirrored_input: bool = False,
        min_detection_confidence: float = 0.5,
        min_presence_confidence: float = 0.5,
        min_tracking_confidence: float = 0.5,
    ):
        self.model_path = resolve_model_path(model)
        self._mp, base_options, vision = _mediapipe()
        options = vision.HandLandmarkerOptions(
            base_options=base_options(model_asset_path=str(self.model_path)),
            running_mode=vision.RunningMode.VIDEO,
            num_hands=num_hands,
            min_hand_detection_confidence=min_detection_confidence,
            min_hand_presence_confidence=min_presence_confidence,
            min_tracking_confidence=min_tracking_confidence,
        )
        try:
            self._landmarker = vision.HandLandmarker.create_from_options(options)
        except (RuntimeError, ValueError) as exc:
            raise VideoInputError(f"{self.model_path}: MediaPipe cannot load this hand model ({exc})") from None
        self.mirrored_input = mirrored_input
        self._last_ms = -1

    def detect(self, rgb: np.ndarray, t: float) -> TrackedHand | None:
        """The hand in one (H, W, 3) uint8 RGB frame at time `t` [s] (increasing), or None."""
        hands = self.detect_hands(rgb, t)
        return hands[0] if hands else None

    def detect_hands(self, rgb: np.ndarray, t: float) -> list[TrackedHand]:
        """Every hand (at most `num_hands`, MediaPipe's order) in one RGB frame at time `t` [s] (increasing),
        each with its tracker label (see `assign_sides` for the side to trust)."""
        ms = max(round(t * 1000), self._last_ms + 1)  # VIDEO mode needs strictly increasing integer ms
        self._last_ms = ms
        image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB, data=np.ascontiguousarray(rgb))
        result = self._landmarker.detect_for_video(image, ms)
        hands = []
        for world_marks, image_marks, categories in zip(
            result.hand_world_landmarks, result.hand_landmarks, result.handedness
        ):
            world = np.array([[p.x, p.y, p.z] for p in world_marks], dtype=float)
            img = np.array([[p.x, p.y, p.z] for p in image_marks], dtype=float)
            label = categories[0].category_name.lower()
            if self.mirrored_input:
                label = other_side(label)
            hands.append(TrackedHand(world, img, label, float(categories[0].score)))
        return hands

    def close(self) -> None:
        self._landmarker.close()

    def __enter__(self) -> HandTracker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def assign_sides(hands: list[TrackedHand]) -> tuple[dict[str, TrackedHand], int]:
    """Each tracked hand under its side, and how many labels the hands' shape overrode.

    A hand's side is its shape's (`geometric_side`) where that is clear, else its label. Two hands on one side:
    the one with the weaker case (a label alone, or the flatter shape) takes the other side. More than two hands
    (a tracker asked for more): the two most confident."""
    ranked = sorted(hands, key=lambda h: -h.score)[:2]
    claims = []  # (side, evidence [m]: the shape's margin, 0 for a label alone, hand)
    for hand in ranked:
        shape, margin = geometric_side(hand.points)
        claims.append((shape or hand.side, margin if shape else 0.0, hand))
    if len(claims) == 2 and claims[0][0] == claims[1][0]:
        weak = 0 if claims[0][1] < claims[1][1] else 1
        side, _, hand = claims[weak]
        claims[weak] = (other_side(side), 0.0, hand)
    by_side = {side: hand for side, _, hand in claims}
    return by_side, sum(hand.side != side for side, hand in by_side.items())


def _open_capture(source: str):
    """An opened `cv2.VideoCapture` of a video file or `camera:N`, or `VideoInputError` saying why not.

    OpenCV's own log lines of a failed open (one per backend it tries: V4L2, FFMPEG, …) are silenced: the error
    raised here says it once."""
    try:
        import cv2
    except ImportError as exc:
        raise VideoInputError(f"video input needs OpenCV ({exc}): pip install 'handmap[video]'") from None
    camera = source.startswith("camera:")
    if camera:
        try:
            device = int(source.split(":", 1)[1])
        except ValueError:
            raise VideoInputError(f"{source!r}: expected camera:N with N a device number") from None
    elif not Path(source).is_file():
        raise VideoInputError(f"{source}: no such video file")
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    try:
        capture = cv2.VideoCapture(device if camera else source)
    finally:
        cv2.utils.logging.setLogLevel(level)
    if not capture.isOpened():
        capture.release()
        what = "no such camera, or it is in use" if camera else "not a video OpenCV can decode"
        raise VideoInputError(f"{source}: OpenCV cannot open it ({what})")
    return capture


def check_capture(source: str) -> None:
    """`VideoInputError` now if OpenCV cannot open `source` (a video file or `camera:N`): a dead camera fails
    before a graph starts, not as a source that plays nothing."""
    _open_capture(source).release()


def open_frames(source: str, max_frames: int | None = None) -> Iterator[tuple[np.ndarray, float]]:
    """RGB frames (H, W, 3) uint8 and their times [s] from a video file or `camera:N`."""
    import cv2

    camera = source.startswith("camera:")
    capture = _open_capture(source)
    fps = capture.get(cv2.CAP_PROP_FPS)
    fps = fps if math.isfinite(fps) and fps > 0 else 30.0
    start = time.monotonic()
    try:
        n = 0
        while max_frames is None or n < max_frames:
            ok, bgr = capture.read()
            if not ok:
                if camera:
                    raise VideoInputError(f"{source}: the camera stopped delivering frames")
                return
            t = time.monotonic() - start if camera else n / fps
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), t
            n += 1
    finally:
        capture.release()


def video_keypoints(
    source: str, model: str | Path | None = None, *, mirrored_input: bool = False, max_frames: int | None = None
) -> Iterator[VideoFrame]:
    """Every frame of `source` (a video file or `camera:N`) through a `HandTracker`."""
    with HandTracker(model, mirrored_input=mirrored_input) as tracker:
        for rgb, t in open_frames(source, max_frames):
            start = time.perf_counter()
            hand = tracker.detect(rgb, t)
            yield VideoFrame(t, hand, (time.perf_counter() - start) * 1e3)
