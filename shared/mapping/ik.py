"""Fingertip inverse kinematics: Levenberg–Marquardt with Sugihara's robust damping, position first.

Per finger, the position task is solved by a damped least-squares step with λ = E + w̄ (E = ½|e|², w̄ the bias
damping; Sugihara 2009), and the orientation task acts only in the position task's (damped) null space, so where
both cannot hold the position holds and the orientation is the closest admissible one. Joint limits are enforced
by projection after every step. All fingers iterate together in batched numpy (fingers are independent chains,
padded to the longest), so one Pinocchio pass serves every finger per iteration. The iteration stops when every
active fingertip is within tolerance, or when an iteration no longer reduces the error (a target out of reach):
the next frame continues from there (warm start).

Finger targets may follow the thumb: target_f = base_f + coupling_f · (current thumb tip), which keeps a
thumb–finger vector exact even where the thumb cannot reach its own target.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shared.hands import HandKinematics

STALL = 0.99  # an iteration that keeps more than this share of the largest position error is the last
MAX_STEP = 0.15  # [rad] largest joint change of one iteration: a trust region near singular configurations


class IKResult(NamedTuple):
    q: np.ndarray  # (nq,) [rad]
    target: np.ndarray  # (F, 3) final position targets [m]
    position_error: np.ndarray  # (F,) [m], 0 for inactive fingers
    orientation_error: np.ndarray  # (F,) [rad], 0 for inactive fingers
    iterations: int
    converged: bool


def _vee_skew(r: np.ndarray) -> np.ndarray:
    """sin(θ)·axis of rotations (A, 3, 3): the orientation error LM steps along (no trigonometry needed)."""
    return 0.5 * np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], axis=1)


def _angle(r: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip((np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))


class FingertipIK:
    def __init__(self, hand: HandKinematics):
        self.hand = hand
        groups = [hand.finger_joint_index[f] for f in hand.fingers]
        self.width = max(len(g) for g in groups)
        self.cols = np.zeros((len(groups), self.width), dtype=np.intp)
        self.valid = np.zeros((len(groups), self.width), dtype=bool)
        for i, g in enumerate(groups):
            self.cols[i, : len(g)] = g
            self.cols[i, len(g) :] = g[0]  # padding points at a real column and is masked out
            self.valid[i, : len(g)] = True
        self.mask = self.valid.astype(float)
        self.thumb = hand.fingers.index("thumb")
        self.lower, self.upper = hand.lower[self.cols], hand.upper[self.cols]
        self.eye = np.eye(self.width)

    def solve(
        self,
        q0: np.ndarray,
        active: np.ndarray,
        base: np.ndarray,
        coupling: np.ndarray,
        rotation: np.ndarray,
        *,
        damping: float,
        tolerance: float,
        max_iterations: int,
        orientation_weight: float,
    ) -> IKResult:
        """Move the `active` fingers (F,) bool from q0 towards targets base + coupling · thumb tip (F, 3), (F,),
        with orientation targets `rotation` (F, 3, 3). Inactive fingers keep q0 exactly."""
        hand = self.hand
        rows = np.flatnonzero(active)
        q = q0.copy()
        n_f = len(hand.fingers)
        pos_err, rot_err = np.zeros(n_f), np.zeros(n_f)
        if len(rows) == 0:
            return IKResult(q, np.zeros((n_f, 3)), pos_err, rot_err, 0, True)
        cols, valid, mask = self.cols[rows], self.valid[rows], self.mask[rows][:, None, :]
        lo, hi = self.lower[rows], self.upper[rows]
        rot_t = rotation[rows]
        eye = self.eye
        lam_o = damping + 1e-3
        best = np.inf
        iterations = 0
        converged = False
        while True:
            pos, rot, jac = hand.tip_poses_and_jacobians(q)
            target = base + coupling[:, None] * pos[self.thumb]
            e_p = target[rows] - pos[rows]
            norm_p = np.sqrt(np.einsum("ij,ij->i", e_p, e_p))
            worst = float(norm_p.max())
            if worst < tolerance:
                converged = True
                break
            if iterations >= max_iterations or worst > STALL * best:
                break
            best = worst
            iterations += 1
            j = jac[rows[:, None], :, cols].transpose(0, 2, 1) * mask  # (A, 6, w)
            jp, jo = j[:, :3], j[:, 3:]
            jpt = jp.transpose(0, 2, 1)
            lam = 0.5 * norm_p**2 + damping + 1e-12  # Sugihara: E + w̄
            a = jpt @ jp + lam[:, None, None] * eye
            if orientation_weight > 0:
                sol = np.linalg.solve(a, np.concatenate([jpt @ e_p[..., None], jpt @ jp], axis=2))
                dq = sol[..., 0]
                null = eye - sol[..., 1:]  # damped null-space projector of the position task
                e_o = _vee_skew(rot_t @ rot[rows].transpose(0, 2, 1))
                jon = jo @ null
                jont = jon.transpose(0, 2, 1)
                resid = e_o - np.einsum("aij,aj->ai", jo, dq)
                dq_o = np.linalg.solve(jont @ jon + lam_o * eye, jont @ resid[..., None])[..., 0]
                dq = dq + orientation_weight * np.einsum("aij,aj->ai", null, dq_o)
            else:
                dq = np.linalg.solve(a, jpt @ e_p[..., None])[..., 0]
            peak = np.abs(dq).max(axis=1, keepdims=True)
            dq = dq * np.minimum(1.0, MAX_STEP / np.maximum(peak, 1e-12))
            q[cols[valid]] = np.clip(q[cols] + dq, lo, hi)[valid]
        pos_err[rows] = norm_p
        rot_err[rows] = _angle(rot_t @ rot[rows].transpose(0, 2, 1))
        return IKResult(q, target, pos_err, rot_err, iterations, converged)
