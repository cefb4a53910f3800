"""Distance-based Cartesian mapping (eqs. 11-16) and its gains (eqs. 17-18).

All positions are in the hand frames (x along the knuckle row towards the index, y towards the fingers, z out of
the palm), which is what lets the same formulas serve every pair of hands. On a left hand x runs the other way,
towards the little finger (`shared.core.sides`): the knuckle row's piecewise map (eq. 14) reads x towards the
index on each hand, so that a left pair maps as its right twins mirrored.
"""

from __future__ import annotations

import itertools

import numpy as np

from shared.algorithms.mapping.gains import distance_gains
from shared.algorithms.mapping.parameters import MappingParameters
from shared.models.hands import HandKinematics
from shared.models.hands.tree import kernel_array

KNUCKLE_ORDER = ("index", "middle", "ring", "little")


def thumb_length(hand: HandKinematics) -> float:
    """Length of the thumb chain [m]: joint origin to joint origin to the tip, at q = 0."""
    points = hand.chain_points(np.zeros(hand.nq), "thumb")
    return float(sum(np.linalg.norm(b - a) for a, b in itertools.pairwise(points)))


class DistanceCartesian:
    """Thumb target from eqs. 12-16, finger targets as thumb + c_s · (PH finger − PH thumb) (eq. 11)."""

    def __init__(self, primary: HandKinematics, target: HandKinematics, params: MappingParameters):
        self.params = params
        self.c_s = thumb_length(target) / thumb_length(primary)
        ph_base = primary.forward(primary.neutral()).base_position
        th_base = target.forward(target.neutral()).base_position
        ph_index = {f: i for i, f in enumerate(primary.fingers)}
        self.ph_thumb = ph_index["thumb"]
        sources = [target.config.finger(f).source for f in target.fingers]
        self.ph_rows = np.array([ph_index[s] for s in sources], dtype=np.intp)  # PH finger of each TH finger
        self.th_thumb = target.fingers.index("thumb")
        # The knuckle row: fingers both hands have, index side first.
        row = [(ph_index[s], i) for s in KNUCKLE_ORDER for i, src in enumerate(sources) if src == s]
        # x towards the index on each hand [+1 right, -1 left]: the knots run index first, decreasing
        self.towards_index_ph = -1.0 if primary.config.side == "left" else 1.0
        self.towards_index_th = -1.0 if target.config.side == "left" else 1.0
        self.knots_ph = np.array([self.towards_index_ph * ph_base[p, 0] for p, _ in row])
        self.knots_th = np.array([self.towards_index_th * th_base[t, 0] for _, t in row])
        gaps_ph = self.knots_ph[:-1] - self.knots_ph[1:]
        self.d = (self.knots_th[:-1] - self.knots_th[1:]) / gaps_ph  # eq. 12, signed: continuous at every knot
        first_ph, first_th = row[0]
        self.ph_first_base = ph_base[first_ph]
        self.th_first_base = th_base[first_th]

    def thumb_x(self, x: float) -> float:
        """Eq. 14: piecewise along the knuckle row, keeping the thumb's place relative to the finger bases; x and
        the result [m] in the PH's and the TH's hand frames."""
        return self.towards_index_th * self._along_row(self.towards_index_ph * x)

    def _along_row(self, x: float) -> float:
        """Eq. 14 on x towards the index [m], both hands."""
        kp, kt = self.knots_ph, self.knots_th
        if x >= kp[0]:
            return float(kt[0] + self.c_s * (x - kp[0]))
        for i in range(len(kp) - 1):
            if x > kp[i + 1]:
                return float(kt[i] + self.d[i] * (x - kp[i]))
        return float(kt[-1] + self.c_s * (x - kp[-1]))

    def thumb_target(self, ph_tips: np.ndarray) -> np.ndarray:
        p_t = ph_tips[self.ph_thumb]
        out = self.th_first_base + self.c_s * (p_t - self.ph_first_base)  # eqs. 15-16 (y, z)
        out[0] = self.thumb_x(float(p_t[0]))
        return out

    def offsets(self, ph_tips: np.ndarray) -> np.ndarray:
        """(F_TH, 3) target of each TH finger relative to the TH thumb tip (eq. 11); the thumb's row is 0."""
        return self.c_s * (ph_tips[self.ph_rows] - ph_tips[self.ph_thumb])

    def gains(self, ph_tips: np.ndarray) -> np.ndarray:
        """(F_TH,) k per TH finger: the thumb's is 1 (eq. 17), the others' from the PH tip distances (eq. 18)."""
        tips = kernel_array(ph_tips)
        return distance_gains(
            tips, self.ph_rows, self.ph_thumb, self.th_thumb, float(self.params.r_in), float(self.params.r_out)
        )
