"""Transition gains k ∈ [0, 1]: 0 = joint mapping, 1 = Cartesian mapping. Both realizations are continuous."""

from __future__ import annotations

import numpy as np


def distance_gain(delta: np.ndarray, r_in: float, r_out: float) -> np.ndarray:
    """Eq. 18 in its smooth form: 1 below r_in, ½(1 + cos(π (δ − r_in)/(r_out − r_in))) between, 0 beyond r_out.

    δ [m] is the primary thumb–finger tip distance. (Eq. 18 as printed has no branch below r_in and jumps there;
    this form is continuous with zero slope at both radii.)
    """
    x = np.clip((np.asarray(delta, dtype=float) - r_in) / (r_out - r_in), 0.0, 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * x))


def workspace_gain(f: np.ndarray) -> np.ndarray:
    """Eq. 22: k = ½(1 − cos(π f)), f ∈ [0, 1] the transition function (1 on H, 0 on H_s)."""
    return 0.5 * (1.0 - np.cos(np.pi * np.minimum(np.maximum(f, 0.0), 1.0)))
