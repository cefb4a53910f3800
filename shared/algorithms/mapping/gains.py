"""Transition gains k ∈ [0, 1]: 0 = joint mapping, 1 = Cartesian mapping. Both realizations are continuous.
The distance-based gains are compiled: the evaluation computes them twice a frame (the mapping's own and the
baselines' reference), and in numpy they cost ~60 µs a call."""

from __future__ import annotations

import numpy as np
from numba import njit

from shared.models.hands.tree_kernel import JIT


@njit(**JIT)
def distance_gain(delta: np.ndarray, r_in: float, r_out: float) -> np.ndarray:
    """Eq. 18 in its smooth form: 1 below r_in, ½(1 + cos(π (δ − r_in)/(r_out − r_in))) between, 0 beyond r_out.

    δ [m] is the primary thumb–finger tip distance. (Eq. 18 as printed has no branch below r_in and jumps there;
    this form is continuous with zero slope at both radii.)
    """
    x = np.minimum(np.maximum((delta - r_in) / (r_out - r_in), 0.0), 1.0)
    return 0.5 * (1.0 + np.cos(np.pi * x))


@njit(**JIT)
def distance_gains(ph_tips, ph_rows, ph_thumb, th_thumb, r_in, r_out):
    """k (F_TH,) of the distance-based realization from the PH tips (F_PH, 3) [m]: each TH finger's from its PH
    finger's distance to the PH thumb (`ph_rows`), the TH thumb's 1 (eq. 17)."""
    delta = np.empty(len(ph_rows))
    for f in range(len(ph_rows)):
        s = 0.0
        for d in range(3):
            e = ph_tips[ph_rows[f], d] - ph_tips[ph_thumb, d]
            s += e * e
        delta[f] = np.sqrt(s)
    k = distance_gain(delta, r_in, r_out)
    k[th_thumb] = 1.0
    return k


@njit(**JIT)
def workspace_gain(f: np.ndarray) -> np.ndarray:
    """Eq. 22: k = ½(1 − cos(π f)), f ∈ [0, 1] the transition function (1 on H, 0 on H_s)."""
    return 0.5 * (1.0 - np.cos(np.pi * np.minimum(np.maximum(f, 0.0), 1.0)))
