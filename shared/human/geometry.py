"""The person's hand measured from keypoints: link lengths of the PH joint structure, calibrated over frames.

The fit moves the PH's joint structure with the *person's* bones, not the PH's: a finger's angles are only
meaningful if the links they turn are as long as the person's. Lengths are measured per frame from the keypoints
and their running median over the first `frames` frames becomes the person's geometry (trackers' bone lengths
jitter by millimetres frame to frame, a median does not). Digit bases are not calibrated: each frame's own MCP
and thumb CMC points are the bases, because the palm is not rigid (it cups and flattens).
"""

from __future__ import annotations

import numpy as np

from shared.errors import ParameterError
from shared.human.chains import ChainGeometry
from shared.human.layouts import DIGIT_POINTS


def link_lengths(palm_points: np.ndarray) -> np.ndarray:
    """(5, 3) [m] lengths of each digit's three links from base to tip, measured on (21, 3) points."""
    chain = palm_points[DIGIT_POINTS]
    return np.sqrt(((chain[:, 1:] - chain[:, :-1]) ** 2).sum(axis=-1))


def person_geometry(palm_points: np.ndarray, lengths: np.ndarray) -> ChainGeometry:
    """The chain geometry of this frame: its digit bases [m] and the calibrated `lengths` (5, 3) [m]."""
    return ChainGeometry(palm_points[DIGIT_POINTS[:, 0]], lengths)


class LengthCalibration:
    """Running median of per-frame link lengths over the first `frames` accepted frames, then fixed."""

    def __init__(self, frames: int = 30):
        if frames < 1:
            raise ParameterError(f"calibration frames {frames}: expected ≥ 1")
        self.frames = frames
        self._samples: list[np.ndarray] = []
        self._lengths: np.ndarray | None = None

    @property
    def done(self) -> bool:
        return len(self._samples) >= self.frames

    @property
    def lengths(self) -> np.ndarray | None:
        """(5, 3) [m] the current estimate, None before the first frame."""
        return self._lengths

    def update(self, measured: np.ndarray) -> np.ndarray:
        """Add one frame's measured (5, 3) lengths [m] while calibrating; return the estimate to use now."""
        if not self.done:
            self._samples.append(measured)
            self._lengths = np.median(np.stack(self._samples), axis=0)
        return self._lengths

    def set(self, lengths: np.ndarray) -> None:
        """Use known lengths (5, 3) [m] (e.g. from an earlier session of the same person); stop calibrating."""
        lengths = np.asarray(lengths, dtype=float)
        if lengths.shape != (5, 3) or not (np.isfinite(lengths).all() and (lengths > 0).all()):
            raise ParameterError(f"link lengths: expected (5, 3) positive finite values [m], got {lengths.shape}")
        self._samples = [lengths] * self.frames
        self._lengths = lengths.copy()
