"""Fingertip poses and Jacobians for the per-frame path, with as few Python-level operations as possible.

`HandKinematics` is the reference (and what everything outside the mapper's hot loop uses); this class computes
the same quantities on its own `pinocchio.Data` with one Pinocchio pass and a handful of batched numpy operations,
which makes a pose + Jacobian evaluation a few microseconds instead of tens. `tests/test_mapper_ik.py` checks
that both agree.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from shared.hands import HandKinematics

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class TipKinematics:
    """Fingertip positions (F, 3) [m], rotations (F, 3, 3) and Jacobians (F, 6, nq) in the hand frame.

    Rows follow `hand.fingers`; Jacobian columns the actuated joints in canonical order (coupled joints folded
    into their drivers, as Pinocchio's mimic joints do). Not thread-safe: one `pinocchio.Data` per instance.
    """

    def __init__(self, hand: HandKinematics):
        model = hand.model
        self.model, self.data = model, model.createData()
        self.tip_ids = [model.getFrameId(hand.config.finger(f).tip) for f in hand.fingers]
        self.to_pin = np.array(
            [model.joints[model.getJointId(j)].idx_q for j in hand.joint_names], dtype=np.intp
        )  # q_pin[to_pin] = q
        self.r_t = np.ascontiguousarray(hand.config.frame.rotation.T)  # root -> hand rotation
        self.origin = np.asarray(hand.config.frame.origin, dtype=float)
        self.q_pin = np.zeros(model.nq)
        self.n = len(self.tip_ids)
        self._ids = self.tip_ids  # the frames of the last `root_poses` call, whose Jacobians `root_jacobians` gives

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (F, 3) [m], rotations (F, 3, 3)) of the fingertips at q (nq,) [rad]."""
        self.q_pin[self.to_pin] = q
        pin.forwardKinematics(self.model, self.data, self.q_pin)
        return self._placements()

    def _placements(self, ids: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The tips' placements after a forward-kinematics pass, into the hand frame."""
        pos, rot = self._root_placements(ids or self.tip_ids)
        return self.to_hand(pos), self.r_t @ rot

    def _root_placements(self, ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """The tips' placements after a forward-kinematics pass, in the root link's frame."""
        model, data, update = self.model, self.data, pin.updateFramePlacement
        h = np.array([update(model, data, i).homogeneous for i in ids])  # (R, 4, 4)
        return h[:, :3, 3], h[:, :3, :3]

    def to_hand(self, points: np.ndarray) -> np.ndarray:
        """Points (..., 3) [m] from the root link's frame into the hand frame."""
        return (points - self.origin) @ self.r_t.T

    def poses_and_jacobians(
        self, q: np.ndarray, rows: list[int] | None = None, cols: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions (R, 3) [m], rotations (R, 3, 3) and Jacobians (R, 6, C) [m/rad; rad/rad] at q, hand frame,
        of the fingers `rows` (default: all, R = F), columns the joints `cols` (default: all, C = nq)."""
        pos, rot = self.root_poses(q, rows)
        jac = self.root_jacobians(cols)
        jac = (self.r_t @ jac.reshape(2 * len(pos), 3, -1)).reshape(len(pos), 6, -1)
        return self.to_hand(pos), self.r_t @ rot, jac

    def root_poses(self, q: np.ndarray, rows: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Positions (R, 3) [m] and rotations (R, 3, 3) of the fingers `rows` at q, in the root link's frame, where
        the IK works (its targets are moved there once per frame). The IK reads these first and asks for the
        Jacobians (`root_jacobians`) only if it steps from q."""
        self.q_pin[self.to_pin] = q
        pin.forwardKinematics(self.model, self.data, self.q_pin)
        self._ids = self.tip_ids if rows is None else [self.tip_ids[i] for i in rows]
        return self._root_placements(self._ids)

    def root_jacobians(self, cols: np.ndarray | None = None) -> np.ndarray:
        """Jacobians (R, 6, C) of the fingers and at the configuration of the last `root_poses` call (whose tip
        placements getFrameJacobian reads), columns the joints `cols` (default: all)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data)  # on the forward-kinematics pass already done
        pick = self.to_pin if cols is None else self.to_pin[cols]
        return np.array([pin.getFrameJacobian(model, data, i, _LWA) for i in self._ids])[:, :, pick]
