"""Keypoint layouts: which point of a tracker's hand skeleton is which joint, and conversion to `mediapipe21`.

The fit works on `mediapipe21`, MediaPipe's 21 hand landmarks (0 wrist; thumb 1–4 CMC, MCP, IP, tip; index 5–8
MCP, PIP, DIP, tip; middle 9–12; ring 13–16; little 17–20). Other trackers' skeletons are converted to it by
picking points, so that no fit code depends on a tracker.

`openxr26` is OpenXR's `XrHandJointEXT` (XR_EXT_hand_tracking): 0 palm, 1 wrist, then per digit the joints at
the proximal end of each bone, metacarpal first, and the tip: thumb 2–5 (metacarpal, proximal, distal, tip),
index 6–10 (metacarpal, proximal, intermediate, distal, tip), middle 11–15, ring 16–20, little 21–25. An OpenXR
joint named after a bone sits at that bone's base, so thumb metacarpal = CMC, thumb proximal = MCP, thumb
distal = IP; finger proximal = MCP, intermediate = PIP, distal = DIP. The palm centre and the four finger
metacarpal bases (finger CMCs) have no MediaPipe counterpart and are dropped. OpenXR tips lie at the skin's end
of the finger, MediaPipe's inside it: calibrate the contact distance (`shared.algorithms.fitting.pinch`) for such input.
"""

from __future__ import annotations

import numpy as np

from shared.core.errors import ParameterError

MEDIAPIPE21 = "mediapipe21"
OPENXR26 = "openxr26"
LAYOUTS = {MEDIAPIPE21: 21, OPENXR26: 26}  # layout → number of points

WRIST = 0
# Row c: digit c's base (thumb CMC, finger MCP) and its next three points up to the tip; digits in PH order.
DIGIT_POINTS = np.array([[1, 2, 3, 4], [5, 6, 7, 8], [9, 10, 11, 12], [13, 14, 15, 16], [17, 18, 19, 20]])
TIPS = DIGIT_POINTS[:, 3]
INDEX_MCP, MIDDLE_MCP, LITTLE_MCP = 5, 9, 17

# Bones as (parent, child) point pairs, for length checks and drawing.
BONES: tuple[tuple[int, int], ...] = tuple(
    [(WRIST, int(r[0])) for r in DIGIT_POINTS] + [(int(r[k]), int(r[k + 1])) for r in DIGIT_POINTS for k in range(3)]
)

# mediapipe21 point i is OpenXR joint OPENXR26_TO_MEDIAPIPE21[i].
OPENXR26_TO_MEDIAPIPE21 = np.array([1, 2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15, 17, 18, 19, 20, 22, 23, 24, 25])


def point_count(layout: str) -> int:
    """Number of points of `layout`, or `ParameterError` naming the known layouts."""
    try:
        return LAYOUTS[layout]
    except KeyError:
        raise ParameterError(f"layout {layout!r}: known layouts are {', '.join(LAYOUTS)}") from None


def to_mediapipe21(points: np.ndarray, layout: str) -> np.ndarray:
    """(..., 21, 3) points in `mediapipe21` order from (..., N, 3) points in `layout` (a view when possible)."""
    point_count(layout)
    if layout == OPENXR26:
        return points[..., OPENXR26_TO_MEDIAPIPE21, :]
    return points
