"""How faithfully a mapping reproduces the primary hand: the seed paper's two figures of merit, per finger.

- joint error (while the Cartesian mapping is enforced, k = 1): ‖q_TH,finger − JointMap(q_PH)_finger‖₂ [rad],
  the norm over the finger's actuated joints — how far the finger's shape departs from the joint map;
- Cartesian error (while the joint mapping is enforced, k = 0): ‖(p_TH,finger − p_TH,thumb) −
  c_s (p_PH,finger − p_PH,thumb)‖₂ / d_open [-], the thumb→fingertip vector of the TH against the PH's scaled by
  c_s (the thumb-length ratio of the distance mapping), normalized by the TH's thumb–index tip distance in the
  open hand (the joint-mapped open PH pose), so hands of different size compare.

The metrics logger, the evaluation and the benchmarks use these same definitions.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from shared.algorithms.mapping.distance import thumb_length
from shared.algorithms.mapping.joint_map import JointMap
from shared.models.hands import HandKinematics
from shared.models.human.motions import open_pose


def open_thumb_index_distance(primary: HandKinematics, target: HandKinematics) -> float:
    tips = target.tip_positions(JointMap(primary, target)(open_pose(primary)))
    return float(np.linalg.norm(tips[target.fingers.index("index")] - tips[target.fingers.index("thumb")]))


class Quality:
    """Per-frame errors of one PH → TH pair (fingers other than the thumb, TH finger names)."""

    def __init__(self, primary: HandKinematics, target: HandKinematics):
        self.primary, self.target = primary, target
        self.joint_map = JointMap(primary, target)
        self.c_s = thumb_length(target) / thumb_length(primary)
        self.d_open = open_thumb_index_distance(primary, target)
        self.fingers = [f for f in target.fingers if f != "thumb"]
        self._rows = [target.fingers.index(f) for f in self.fingers]
        self._ph_rows = [primary.fingers.index(target.config.finger(f).source) for f in self.fingers]
        self._cols = [target.finger_joint_index[f] for f in self.fingers]
        self._th_thumb = target.fingers.index("thumb")
        self._ph_thumb = primary.fingers.index("thumb")

    def joint_errors(self, q_primary: np.ndarray, q_target: np.ndarray) -> np.ndarray:
        """(F−1,) [rad] per non-thumb finger."""
        diff = q_target - self.joint_map(q_primary)
        return np.array([np.linalg.norm(diff[c]) for c in self._cols])

    def cartesian_errors(
        self, q_primary: np.ndarray, q_target: np.ndarray, ph_tips: np.ndarray | None = None
    ) -> np.ndarray:
        """(F−1,) [-] per non-thumb finger, normalized by the open-hand thumb–index distance. `ph_tips`: the PH
        fingertips at `q_primary` [m] if the caller has them already."""
        ph = self.primary.tip_positions(q_primary) if ph_tips is None else ph_tips
        th = self.target.tip_positions(q_target)
        ph_vec = ph[self._ph_rows] - ph[self._ph_thumb]
        th_vec = th[self._rows] - th[self._th_thumb]
        return np.linalg.norm(th_vec - self.c_s * ph_vec, axis=1) / self.d_open


@dataclass
class QualityMeans:
    """Running means of the two errors over the frames where each finger's gain is exactly 1 (joint error)
    or exactly 0 (Cartesian error)."""

    fingers: list[str]
    joint_sum: dict[str, float] = field(default_factory=dict)
    joint_n: dict[str, int] = field(default_factory=dict)
    cart_sum: dict[str, float] = field(default_factory=dict)
    cart_n: dict[str, int] = field(default_factory=dict)

    def add(
        self,
        quality: Quality,
        q_primary: np.ndarray,
        q_target: np.ndarray,
        k: dict[str, float],
        ph_tips: np.ndarray | None = None,
    ) -> None:
        ones = [f for f in self.fingers if k.get(f) == 1.0]
        zeros = [f for f in self.fingers if k.get(f) == 0.0]
        if ones:
            err = dict(zip(quality.fingers, quality.joint_errors(q_primary, q_target)))
            for f in ones:
                self.joint_sum[f] = self.joint_sum.get(f, 0.0) + float(err[f])
                self.joint_n[f] = self.joint_n.get(f, 0) + 1
        if zeros:
            err = dict(zip(quality.fingers, quality.cartesian_errors(q_primary, q_target, ph_tips)))
            for f in zeros:
                self.cart_sum[f] = self.cart_sum.get(f, 0.0) + float(err[f])
                self.cart_n[f] = self.cart_n.get(f, 0) + 1

    def means(self) -> dict[str, dict[str, float | None]]:
        def mean(s: dict, n: dict, f: str) -> float | None:
            return s[f] / n[f] if n.get(f) else None

        return {
            f: {
                "joint_error_rad": mean(self.joint_sum, self.joint_n, f),
                "cartesian_error_norm": mean(self.cart_sum, self.cart_n, f),
            }
            for f in self.fingers
        }
