"""Checks that keep bad tracker frames away from the fit and the mapper.

Each check raises `MessageError(reason, detail)`; `reason` is the stable tag under which a source counts its
rejections: `point_count`, `nonfinite`, `all_zero`, `bone_length`, `wrong_side`, `time_backwards`.
"""

from __future__ import annotations

import numpy as np

from shared.core.errors import MessageError
from shared.core.sides import SIDES, check_side  # noqa: F401 (the keypoint input imports them from here)
from shared.models.human.layouts import BONES, MEDIAPIPE21, MIDDLE_MCP, WRIST, point_count, to_mediapipe21
from shared.models.human.palm import chirality, mirror, palm_frame, to_palm

# Plausible lengths [m] for any adult or child hand seen by a tracker, generous enough for its noise: wrist to the
# middle MCP, and every other bone of `BONES` (wrist to digit bases, phalanges, thumb metacarpal).
PALM_LENGTH_RANGE = (0.04, 0.16)
BONE_LENGTH_RANGE = (0.003, 0.15)
# A hand of the wrong side shows its fingers flexed out of the back of the hand: its `chirality` is below this.
WRONG_SIDE_BELOW = -0.006  # [m]


def check_points(points: np.ndarray, layout: str = MEDIAPIPE21) -> np.ndarray:
    """(21, 3) float `mediapipe21` points [m] from one frame in `layout`, or `MessageError`.

    Checks the point count, finite values and a frame that is not all zeros (what some trackers send for "no
    hand").
    """
    expected = point_count(layout)
    points = np.asarray(points, dtype=float)
    if points.shape != (expected, 3):
        raise MessageError("point_count", f"keypoints have shape {points.shape}, expected ({expected}, 3) for {layout}")
    if not np.isfinite(points).all():
        bad = sorted({int(i) for i in np.flatnonzero(~np.isfinite(points).all(axis=1))})
        raise MessageError("nonfinite", f"keypoint(s) {bad} are NaN or infinite")
    if not points.any():
        raise MessageError("all_zero", "every keypoint is (0, 0, 0): no hand in this frame")
    return np.ascontiguousarray(to_mediapipe21(points, layout))


_PAIRS = np.array([(WRIST, MIDDLE_MCP), *BONES])
_PARENT, _CHILD = _PAIRS[:, 0].copy(), _PAIRS[:, 1].copy()
_LOW2 = np.array([PALM_LENGTH_RANGE[0]] + [BONE_LENGTH_RANGE[0]] * len(BONES)) ** 2
_HIGH2 = np.array([PALM_LENGTH_RANGE[1]] + [BONE_LENGTH_RANGE[1]] * len(BONES)) ** 2
_PAIR_LIMITS = list(zip(_PARENT.tolist(), _CHILD.tolist(), _LOW2.tolist(), _HIGH2.tolist()))


def check_bones(points: np.ndarray) -> None:
    """`MessageError("bone_length")` naming the first bone of (21, 3) points outside the plausible range.

    The first "bone" is the palm (wrist to middle MCP, `PALM_LENGTH_RANGE`), the others `BONES`.
    """
    d = points[_CHILD] - points[_PARENT]
    length2 = np.einsum("ij,ij->i", d, d)
    bad = (length2 < _LOW2) | (length2 > _HIGH2)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        lo, hi = np.sqrt(_LOW2[i]) * 1e3, np.sqrt(_HIGH2[i]) * 1e3
        name = "wrist to middle MCP" if i == 0 else f"bone {_PARENT[i]}→{_CHILD[i]}"
        raise MessageError("bone_length", f"{name} is {np.sqrt(length2[i]) * 1e3:.1f} mm, expected {lo:g}–{hi:g} mm")


def check_chirality(palm_points: np.ndarray, side: str) -> None:
    """`MessageError("wrong_side")` when palm-frame points (of a hand already mirrored if left) look mirrored."""
    score = chirality(palm_points)
    if score < WRONG_SIDE_BELOW:
        raise MessageError(
            "wrong_side",
            f"the keypoints look like a {'right' if side == 'left' else 'left'} hand, the input side is {side} "
            f"(fingers {-score * 1e3:.0f} mm behind the palm plane on average)",
        )


def geometric_side(points: np.ndarray) -> tuple[str | None, float]:
    """The side a hand's (21, 3) mediapipe21 points [m] have by their shape, and by how much: ("right" or
    "left", |chirality| [m]), or (None, |chirality|) when the fingers lie too near the palm plane to tell (within
    `-WRONG_SIDE_BELOW`, e.g. a flat hand). A tracker's handedness label can swap; the geometry cannot (a mirror
    image is no rotation of a hand)."""
    origin, rotation = palm_frame(points)
    score = chirality(to_palm(points, origin, rotation))
    if abs(score) < -WRONG_SIDE_BELOW:
        return None, abs(score)
    return ("right" if score > 0 else "left"), abs(score)


def check_time(t: float, previous: float | None) -> None:
    """`MessageError("time_backwards")` when the frame time `t` [s] is not after the previous frame's."""
    if previous is not None and not t > previous:
        raise MessageError("time_backwards", f"frame time {t:.6f} s is not after the previous frame's {previous:.6f} s")


def checked_frame(
    points: np.ndarray, side: str, layout: str = MEDIAPIPE21
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run every per-frame check on one frame; return what the fit needs, computed once.

    Returns the (21, 3) mediapipe21 points [m] as a right hand (mirrored if `side` is left), the palm origin (3,)
    [m] and rotation (3, 3) of those points, and the points in that palm frame (21, 3) [m].
    """
    right = check_points(points, layout)
    if side == "left":
        right = mirror(right)
    rows = right.tolist()  # the bone check in floats: 21 lengths cost less than the numpy calls
    for parent, child, low2, high2 in _PAIR_LIMITS:
        (ax, ay, az), (bx, by, bz) = rows[parent], rows[child]
        length2 = (bx - ax) ** 2 + (by - ay) ** 2 + (bz - az) ** 2
        if not low2 <= length2 <= high2:
            check_bones(right)  # raises, naming the bone
    origin, rotation = palm_frame(right)
    palm_points = to_palm(right, origin, rotation)
    check_chirality(palm_points, side)
    return right, origin, rotation, palm_points
