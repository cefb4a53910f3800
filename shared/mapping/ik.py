"""Fingertip inverse kinematics: Levenberg–Marquardt with Sugihara's robust damping, position first.

All active fingers are solved together, as one least-squares problem over their joints, because a finger's
position target may follow the thumb: target_f = base_f + c_f · (thumb tip), c_f ∈ [0, 1] (the mapper sets
c_f = k_f, so at k_f = 1 the task is the thumb→finger vector). The task's Jacobian is J_f − c_f J_thumb: the
thumb moves towards the finger as well as the finger towards the thumb, so thumb and finger meet wherever both
can reach, even where the thumb's own target is out of reach.

Per iteration:
- position tasks, stacked and weighted: every finger's task weight 1, the thumb's own target weight
  `THUMB_WEIGHT` while some finger follows the thumb (so a thumb target out of reach costs the thumb–finger
  contact at most ~THUMB_WEIGHT² of the thumb's error), else 1;
- joint limits as an active set: a joint at a limit whose gradient pushes it outwards is frozen for the step
  (so a contact that lies at a joint limit, as on the three-finger hand, is still reached), and every step is
  projected into the limits;
- the step is damped least squares with λ = E + w̄ (E = ½|W e|², w̄ the bias damping; Sugihara 2009);
- the orientation tasks act only in the (damped) null space of the stacked position tasks, so where position and
  orientation cannot both hold, the position holds and the orientation is the closest admissible one;
- a trust region `MAX_STEP` caps the largest joint change of one iteration.
The iteration stops when every active position error is within tolerance, at the iteration cap, or when an
iteration no longer reduces the weighted error (a target out of reach): the next frame continues from there
(warm start).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv

from shared.hands import HandKinematics
from shared.mapping.tips import TipKinematics

STALL = 0.998  # an accepted step that keeps more than this share of the weighted squared error is the last
MAX_STEP = 0.15  # [rad] largest joint change of one iteration: a trust region near singular configurations
THUMB_WEIGHT = 0.01  # [-] weight of the thumb's own position target while some finger follows the thumb
MAX_DAMPING_GROWTH = 1e4  # [-] a step rejected with the damping raised this much ends the iteration
LIMIT_EPS = 1e-9  # [rad] a joint this close to a limit counts as at the limit


class IKResult(NamedTuple):
    q: np.ndarray  # (nq,) [rad]
    target: np.ndarray  # (F, 3) final position targets [m]
    position_error: np.ndarray  # (F,) [m], 0 for inactive fingers
    orientation_error: np.ndarray  # (F,) [rad], 0 for inactive fingers
    iterations: int
    converged: bool


_VEE_I, _VEE_J = np.array([2, 0, 1]), np.array([1, 2, 0])


def _vee_skew(r: np.ndarray) -> np.ndarray:
    """sin(θ)·axis of rotations (A, 3, 3): the orientation error LM steps along (no trigonometry needed)."""
    return 0.5 * (r[:, _VEE_I, _VEE_J] - r[:, _VEE_J, _VEE_I])


def _spd_solve(h: np.ndarray, b: np.ndarray) -> np.ndarray:
    """h⁻¹ b for a symmetric positive definite h (damped normal equations): LAPACK's Cholesky solve directly,
    which costs a third of `numpy.linalg.solve`'s wrapper at these sizes."""
    _, x, info = dposv(h, b)
    return x if info == 0 else np.linalg.lstsq(h, b, rcond=None)[0]


def _spd_solve_with_projector(h, grad, ata, eye) -> tuple[np.ndarray, np.ndarray]:
    """(h⁻¹ grad, I − h⁻¹ ata): the damped step and the damped null-space projector of the position tasks."""
    sol = _spd_solve(h, np.concatenate([grad[:, None], ata], axis=1))
    return sol[:, 0], eye - sol[:, 1:]


def _angle(r: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip((np.trace(r, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))


class FingertipIK:
    def __init__(self, hand: HandKinematics, tips: TipKinematics | None = None):
        self.hand = hand
        self.tips = tips if tips is not None else TipKinematics(hand)
        self.groups = [np.asarray(hand.finger_joint_index[f], dtype=np.intp) for f in hand.fingers]
        self.thumb = hand.fingers.index("thumb")
        self._eye: dict[int, np.ndarray] = {}

    def _identity(self, n: int) -> np.ndarray:
        eye = self._eye.get(n)
        if eye is None:
            eye = self._eye[n] = np.eye(n)
        return eye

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
        frame_step: float = np.inf,
    ) -> IKResult:
        """Move the `active` fingers (F,) bool from q0 [rad] towards the position targets base + coupling · thumb
        tip (F, 3) [m], (F,) [-] and the orientation targets `rotation` (F, 3, 3), hand frame. Inactive fingers keep
        q0 exactly; the thumb's coupling must be 0. No joint ends further than `frame_step` [rad] from q0."""
        hand = self.hand
        rows = np.flatnonzero(active)
        q = q0.copy()
        n_f = len(hand.fingers)
        pos_err, rot_err = np.zeros(n_f), np.zeros(n_f)
        if len(rows) == 0:
            return IKResult(q, np.zeros((n_f, 3)), pos_err, rot_err, 0, True)
        cols = np.concatenate([self.groups[r] for r in rows])
        n = len(cols)
        box_lo = np.maximum(hand.lower[cols], q0[cols] - frame_step)  # joint limits ∩ the per-frame trust region
        box_hi = np.minimum(hand.upper[cols], q0[cols] + frame_step)
        lo, hi = box_lo + LIMIT_EPS, box_hi - LIMIT_EPS
        c = coupling[rows]
        followers = bool(np.any(c > 0.0))
        weight = np.ones(len(rows))
        weight[rows == self.thumb] = THUMB_WEIGHT if followers else 1.0
        w3 = np.repeat(weight, 3)
        rot_t = rotation[rows]
        eye = self._identity(n)
        lam_o = (damping + 1e-3) * eye
        use_o = orientation_weight > 0
        n_a = len(rows)
        need = [int(r) for r in rows]  # the fingers whose tips the IK reads: the active ones and the thumb
        if self.thumb not in need:
            need.append(self.thumb)
        thumb = need.index(self.thumb)
        wc = (weight * c)[:, None, None]  # (A, 1, 1)
        best, best_q, mu = np.inf, q, 1.0
        iterations = 0
        converged = False
        while True:
            pos, rot, jac = self.tips.poses_and_jacobians(q, need)
            e_p = (base[rows] + c[:, None] * pos[thumb]) - pos[:n_a]
            sq = np.einsum("ij,ij->i", e_p, e_p)
            ew = w3 * e_p.ravel()
            cost = float(ew @ ew)
            if cost < best:  # accepted: continue from here, with less damping
                stalled = cost > STALL * best
                best, best_q, state = cost, q, (pos, rot, jac, sq, ew)
                mu = max(mu / 3.0, 1.0)
                if sq.max() < tolerance * tolerance:
                    converged = True
                    break
                if stalled:
                    break
            else:  # rejected: back to the best point, more damping (Levenberg–Marquardt)
                q = best_q
                pos, rot, jac, sq, ew = state
                cost = best
                mu *= 8.0
                if mu > MAX_DAMPING_GROWTH:
                    break
            if iterations >= max_iterations:
                break
            iterations += 1
            jsel = jac[:, :, cols]
            aw3 = weight[:, None, None] * jsel[:n_a, :3]  # (A, 3, n) weighted task Jacobians
            if followers:
                aw3 -= wc * jsel[thumb, :3]  # d(p_f − c_f p_thumb)/dq
            aw = aw3.reshape(-1, n)
            lam = mu * (0.5 * cost + damping) + 1e-12  # Sugihara: E + w̄, raised after a rejected step
            qc = q[cols]
            limited = (qc <= lo) | (qc >= hi)
            frozen = None
            for _ in range(3):  # active set: freeze the joints the step would push out of their limits
                grad = aw.T @ ew
                ata = aw.T @ aw
                dq, null = _spd_solve_with_projector(ata + lam * eye, grad, ata, eye)
                if not limited.any():
                    break
                outward = ((qc <= lo) & (dq < 0.0)) | ((qc >= hi) & (dq > 0.0))
                if not outward.any():
                    break
                frozen = outward if frozen is None else frozen | outward
                aw[:, frozen] = 0.0
                limited &= ~frozen
            if use_o and mu <= 1.0:  # after a rejected step, a pure position step
                jo = jsel[:n_a, 3:].reshape(-1, n)  # (3A, n), a copy (fancy indexing)
                if frozen is not None:
                    jo[:, frozen] = 0.0
                e_o = _vee_skew(rot_t @ rot[:n_a].transpose(0, 2, 1)).ravel()
                jon = jo @ null
                dq_o = _spd_solve(jon.T @ jon + lam_o, jon.T @ (e_o - jo @ dq))
                dq = dq + orientation_weight * (null @ dq_o)
            peak = np.abs(dq).max()
            if peak > MAX_STEP:
                dq *= MAX_STEP / peak
            q = q.copy()
            q[cols] = np.minimum(np.maximum(qc + dq, box_lo), box_hi)
        q = best_q
        pos, rot, _, sq, _ = state
        norm_p = np.sqrt(sq)
        pos_err[rows] = norm_p
        rot_err[rows] = _angle(rot_t @ rot[:n_a].transpose(0, 2, 1))
        target = base + coupling[:, None] * pos[thumb]
        return IKResult(q, target, pos_err, rot_err, iterations, converged)
