"""The palm frame estimated from keypoints, mirroring of left hands, and the hand's chirality.

Trackers give points in their own frame (MediaPipe's world landmarks: camera-aligned, centred near the hand), so
the fit first expresses the points in a frame attached to the palm, with the PH hand frame's meaning: origin at
the wrist, y from the wrist to the middle-finger MCP, x along the knuckle row from the little-finger MCP towards
the index MCP (made orthogonal to y), z = x × y the palm normal, pointing the way the palm faces (fingers flex
towards +z). For a left hand this z would point out of the back of the hand; such input is mirrored first
(`mirror`), so that one right-handed model fits both.
"""

from __future__ import annotations

import math

import numpy as np

from shared.models.human.layouts import DIGIT_POINTS, INDEX_MCP, LITTLE_MCP, MIDDLE_MCP, WRIST

_MIRROR = np.array([-1.0, 1.0, 1.0])
# Points whose height above the palm plane tells a right hand from a left one: finger PIP, DIP, tips and the
# thumb's IP and tip (they flex towards +z, and hyperextend only a little).
CHIRAL_POINTS = np.concatenate([DIGIT_POINTS[1:, 1:].ravel(), DIGIT_POINTS[0, 2:]])
_CHIRAL = CHIRAL_POINTS


def mirror(points: np.ndarray) -> np.ndarray:
    """Points reflected through their frame's y–z plane (x negated): a left hand becomes a right hand."""
    return points * _MIRROR


def palm_frame(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origin (3,) [m] and rotation (3, 3) (columns x, y, z in the input frame) of the palm frame of (21, 3) points.

    In plain floats: a dozen numpy calls on 3-vectors would cost more than the arithmetic.
    """
    origin = points[WRIST]
    index, middle, little = points[INDEX_MCP].tolist(), points[MIDDLE_MCP].tolist(), points[LITTLE_MCP].tolist()
    return origin, np.array(palm_axes(origin.tolist(), index, middle, little))


def palm_axes(
    wrist: list[float], index_mcp: list[float], middle_mcp: list[float], little_mcp: list[float]
) -> list[list[float]]:
    """The rotation of `palm_frame` as nested lists (rows), from its four points [m] as floats."""
    (wx, wy, wz), (mx, my, mz) = wrist, middle_mcp
    (ix, iy, iz), (lx, ly, lz) = index_mcp, little_mcp
    yx, yy, yz = mx - wx, my - wy, mz - wz
    n = math.sqrt(yx * yx + yy * yy + yz * yz)
    yx, yy, yz = yx / n, yy / n, yz / n
    xx, xy, xz = ix - lx, iy - ly, iz - lz
    dot = xx * yx + xy * yy + xz * yz
    xx, xy, xz = xx - dot * yx, xy - dot * yy, xz - dot * yz
    n = math.sqrt(xx * xx + xy * xy + xz * xz)
    xx, xy, xz = xx / n, xy / n, xz / n
    zx, zy, zz = xy * yz - xz * yy, xz * yx - xx * yz, xx * yy - xy * yx
    return [[xx, yx, zx], [xy, yy, zy], [xz, yz, zz]]


def to_palm(points: np.ndarray, origin: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """(N, 3) input-frame points in the palm frame [m]."""
    return (points - origin) @ rotation


def chirality(palm_points: np.ndarray) -> float:
    """Mean height [m] of the finger joints and thumb tip above the palm plane (palm frame, (21, 3) points).

    Positive or near zero for the side the frame assumes; clearly negative (the fingers "flexing" out of the back
    of the hand) for a hand of the other side.
    """
    return float(palm_points[_CHIRAL, 2].sum()) / _CHIRAL.size
