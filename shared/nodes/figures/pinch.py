"""Thumb–finger tip distances of a target hand, in one place for every figure that reports them: the `input`
block's `th_*_min_mm` (shared/nodes/figures/keypoint_input.py) and the `mapping` block's tip-to-tip gaps while the PH
tips touch (shared/nodes/figures/session.py).

- `TipGaps`: a target hand's thumb–finger tip distances [m] per non-thumb finger, from tip positions (the
  simulator's, in a HandState) or from joints (forward kinematics of a command).
- `TouchGaps`: the commanded and the simulated distances over the moments the PH thumb and the finger's source
  tip touch (closer than PH_TOUCH), as the evaluation's tip-to-tip figures define them
  (shared/apps/evaluation/metrics.py `tip_contacts`): a state counts when the newest command it had applied maps a
  PH frame whose tips touch. Constant memory: running minimum, sum and maximum.
"""

from __future__ import annotations

import math
from collections import OrderedDict

import numpy as np

from shared.models.hands import HandKinematics
from shared.models.human.motions import PH_TOUCH
from shared.wire.messages import HandState

FRAMES_KEPT = 4096  # PH frames remembered per hand for joining the simulator's receipts with their PH pose


class TipGaps:
    """One target hand's thumb–finger tip distances, per non-thumb finger (the hand's order)."""

    def __init__(self, target: HandKinematics):
        self.kin = target
        names = list(target.fingers)
        self.thumb = names.index("thumb")
        self.fingers = [f for f in names if f != "thumb"]
        self.rows = [names.index(f) for f in self.fingers]
        self.sources = [target.config.finger(f).source for f in self.fingers]

    def distances(self, tips: np.ndarray) -> np.ndarray:
        """(F−1,) [m] from (F, 3) tip positions in the hand's finger order."""
        return np.linalg.norm(tips[self.rows] - tips[self.thumb], axis=1)

    def of_joints(self, q: np.ndarray) -> np.ndarray | None:
        """(F−1,) [m] of the actuated joints `q` (None: not a valid pose of this hand)."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.kin.nq,) or not np.isfinite(q).all():
            return None
        return self.distances(self.kin.tip_positions(q))

    def of_state(self, state: HandState) -> np.ndarray | None:
        """(F−1,) [m] of the simulator's reported tip positions (None: a finger missing)."""
        by_name = {f.finger: f.tip_position for f in state.fingers}
        if not set(self.kin.fingers) <= set(by_name):
            return None
        tips = np.array([[p.x, p.y, p.z] for p in (by_name[f] for f in self.kin.fingers)])
        return self.distances(tips)


class _Running:
    def __init__(self, n: int):
        self.min = np.full(n, math.inf)
        self.max = np.full(n, -math.inf)
        self.sum = np.zeros(n)
        self.count = np.zeros(n, dtype=np.int64)

    def add(self, values: np.ndarray, mask: np.ndarray) -> None:
        np.minimum(self.min, np.where(mask, values, math.inf), out=self.min)
        np.maximum(self.max, np.where(mask, values, -math.inf), out=self.max)
        self.sum += np.where(mask, values, 0.0)
        self.count += mask

    def figures(self, i: int) -> tuple[float | None, float | None, float | None]:
        if not self.count[i]:
            return None, None, None
        return float(self.min[i] * 1e3), float(self.sum[i] / self.count[i] * 1e3), float(self.max[i] * 1e3)


class TouchGaps:
    """The TH thumb–finger gaps [mm] while the PH tips touch: commanded (each mapped frame) and simulated (each
    state), per non-thumb finger of the target."""

    def __init__(self, primary: HandKinematics, target: HandKinematics):
        self.primary = primary
        self.gaps = TipGaps(target)
        self._ph_thumb = primary.fingers.index("thumb")
        self._ph_rows = [primary.fingers.index(s) for s in self.gaps.sources]
        n = len(self.gaps.fingers)
        self.frames = np.zeros(n, dtype=np.int64)
        self.command = _Running(n)
        self.sim = _Running(n)
        self._touch_by_frame: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()
        self._current: np.ndarray | None = None  # the touch mask of the newest command the simulator applied

    def add_mapped(
        self,
        source_seq: int,
        source_stamp_ns: int,
        q_primary: np.ndarray,
        q_target: np.ndarray,
        ph_tips: np.ndarray | None = None,
    ) -> None:
        """One mapped frame: the PH pose and the command made of it (`ph_tips`: the PH fingertips [m], if known)."""
        q_primary = np.asarray(q_primary, dtype=float)
        if q_primary.shape != (self.primary.nq,) or not np.isfinite(q_primary).all():
            return
        ph = self.primary.tip_positions(q_primary) if ph_tips is None else ph_tips
        touch = np.linalg.norm(ph[self._ph_rows] - ph[self._ph_thumb], axis=1) < PH_TOUCH
        self._touch_by_frame[(source_seq, source_stamp_ns)] = touch
        if len(self._touch_by_frame) > FRAMES_KEPT:
            self._touch_by_frame.popitem(last=False)
        if touch.any() and (gaps := self.gaps.of_joints(q_target)) is not None:
            self.frames += touch
            self.command.add(gaps, touch)

    def add_state(self, state: HandState) -> None:
        """One simulator state: its receipts say which commands it had applied, its tips where they went."""
        for receipt in state.receipts:
            touch = self._touch_by_frame.get((receipt.lineage.source_seq, receipt.lineage.source_stamp_ns))
            if touch is not None:
                self._current = touch
        if self._current is None or not self._current.any():
            return
        if (gaps := self.gaps.of_state(state)) is not None:
            self.sim.add(gaps, self._current)

    def figures(self) -> dict[str, dict]:
        """Per finger: `ph_touch_frames` (mapped frames with the PH tips touching), `gap_command_mm_{min,mean,max}`
        over them, `sim_touch_states` (simulator states following such a frame), `gap_sim_mm_{min,mean,max}`."""
        out = {}
        for i, finger in enumerate(self.gaps.fingers):
            c, s = self.command.figures(i), self.sim.figures(i)
            out[finger] = {
                "ph_touch_frames": int(self.frames[i]),
                "gap_command_mm_min": c[0],
                "gap_command_mm_mean": c[1],
                "gap_command_mm_max": c[2],
                "sim_touch_states": int(self.sim.count[i]),
                "gap_sim_mm_min": s[0],
                "gap_sim_mm_mean": s[1],
                "gap_sim_mm_max": s[2],
            }
        return out
