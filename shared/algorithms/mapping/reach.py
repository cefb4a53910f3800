"""Can a hand's thumb and finger tips meet at all? The smallest thumb–finger tip distance over the joint space.

This is what decides whether "the TH tips meet when the PH tips meet" is achievable for a pair: where the
smallest distance is above the contact bound, no mapping can do better than it. Computed by bounded least
squares on the two fingers' joints (the others do not move either tip) from several deterministic starts.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from shared.models.hands import HandKinematics

SEEDS = 8  # starts: mid-range, then seeded uniform draws within the limits


class ClosestApproach(NamedTuple):
    finger: str
    distance: float  # [m] smallest thumb–finger tip distance found
    q: np.ndarray  # (nq,) [rad] a configuration reaching it (the other fingers at neutral)


def closest_approach(hand: HandKinematics, finger: str, seeds: int = SEEDS) -> ClosestApproach:
    """Smallest distance between the thumb tip and `finger`'s tip over the two fingers' joint ranges."""
    idx = np.concatenate([hand.finger_joint_index["thumb"], hand.finger_joint_index[finger]])
    lo, hi = hand.lower[idx], hand.upper[idx]
    thumb, row = hand.fingers.index("thumb"), hand.fingers.index(finger)
    q = hand.neutral().copy()

    def gap(x: np.ndarray) -> np.ndarray:
        q[idx] = x
        tips = hand.tip_positions(q)
        return tips[thumb] - tips[row]

    best_d, best_x = np.inf, (lo + hi) / 2
    rng = np.random.default_rng(0)
    for seed in range(seeds):
        start = (lo + hi) / 2 if seed == 0 else rng.uniform(lo, hi)
        fit = least_squares(gap, start, bounds=(lo, hi), xtol=1e-12, ftol=1e-12, gtol=1e-12)
        d = float(np.linalg.norm(fit.fun))
        if d < best_d:
            best_d, best_x = d, fit.x
        if d < 1e-7:
            break
    out = hand.neutral().copy()
    out[idx] = best_x
    return ClosestApproach(finger, best_d, out)
