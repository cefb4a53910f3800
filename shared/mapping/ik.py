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
  from the start, and a joint that the step would take past a limit stops there while the others are solved
  again (so a contact that lies at a joint limit, as on the three-finger hand, is still reached); every step is
  projected into the limits;
- the step is damped least squares with λ = E + w̄ (E = ½|W e|², w̄ the bias damping; Sugihara 2009);
- the orientation tasks act only in the (damped) null space of the stacked position tasks, so where position and
  orientation cannot both hold, the position holds and the orientation is the closest admissible one;
- a trust region `MAX_STEP` caps the largest joint change of one iteration.
The iteration stops when every active position error is within tolerance, at the iteration cap, or when an
iteration reduces the weighted squared error by less than 1 − STALL (a target out of reach, or moving faster
than the joints may follow): the next frame continues from there (warm start). The work happens in the root
link's frame, where Pinocchio computes; the targets are moved there once per frame.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv

from shared.hands import HandKinematics
from shared.mapping.tips import TipKinematics

STALL = 0.95  # an accepted step that keeps more than this share of the weighted squared error is the last
# of the frame: a step that gains under 5 % is not worth its ~100 µs inside the frame, the next frame goes on
MAX_STEP = 0.15  # [rad] largest joint change of one iteration: a trust region near singular configurations
THUMB_WEIGHT = 0.01  # [-] weight of the thumb's own position target while some finger follows the thumb
MAX_DAMPING_GROWTH = 1e4  # [-] a step rejected with the damping raised this much ends the iteration
LIMIT_EPS = 1e-9  # [rad] a joint this close to a limit counts as at the limit
SECONDARY_ITERATIONS = 1  # [-] iterations per frame at most once every position is within tolerance
SECONDARY_MAX_STEP = 0.03  # [rad] largest joint change of the secondary task in one iteration
SECONDARY_DAMPING = 1e-3  # [-] damping of the secondary (orientation) solve
SECONDARY_TOLERANCE = 1e-3  # [rad] a secondary step smaller than this (every position within tolerance) ends it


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


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles [rad] of the rotations a_i b_iᵀ (A, 3, 3), from trace(a bᵀ) = Σ a ⊙ b (no matrix product)."""
    cos = ((a * b).sum(axis=(1, 2)) - 1.0) / 2.0
    return np.arccos(np.minimum(np.maximum(cos, -1.0), 1.0))


class ActiveSet(NamedTuple):
    """What depends only on which fingers are active: computed once per set of active fingers."""

    rows: np.ndarray  # the active fingers
    cols: np.ndarray  # their joints
    lower: np.ndarray  # their joint limits
    upper: np.ndarray
    joint_rows: np.ndarray  # (n,) each joint's finger (a row of the hand's fingers)
    row3: np.ndarray  # (3A,) each position-task row's active finger
    need: list[int]  # the fingers whose tips the IK reads: the active ones, then the thumb if inactive
    thumb: int  # the thumb's row in `need`
    is_thumb: np.ndarray  # (A,) bool: which active row is the thumb
    eye: np.ndarray
    reg: np.ndarray


class FingertipIK:
    def __init__(self, hand: HandKinematics, tips: TipKinematics | None = None):
        self.hand = hand
        self.tips = tips if tips is not None else TipKinematics(hand)
        self.groups = [np.asarray(hand.finger_joint_index[f], dtype=np.intp) for f in hand.fingers]
        self.thumb = hand.fingers.index("thumb")
        self._active_sets: dict[bytes, ActiveSet] = {}

    def active_set(self, active: np.ndarray) -> ActiveSet:
        key = active.tobytes()
        aset = self._active_sets.get(key)
        if aset is None:
            rows = np.flatnonzero(active)
            cols = np.concatenate([self.groups[r] for r in rows])
            need = [int(r) for r in rows]
            if self.thumb not in need:
                need.append(self.thumb)
            eye = np.eye(len(cols))
            aset = self._active_sets[key] = ActiveSet(
                rows,
                cols,
                self.hand.lower[cols],
                self.hand.upper[cols],
                np.repeat(rows, [len(self.groups[r]) for r in rows]),
                np.repeat(np.arange(len(rows)), 3),
                need,
                need.index(self.thumb),
                rows == self.thumb,
                eye,
                SECONDARY_DAMPING * eye,
            )
        return aset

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
        posture: np.ndarray | None = None,
        posture_weight: np.ndarray | None = None,
        task_weight: np.ndarray | None = None,
    ) -> IKResult:
        """Move the `active` fingers (F,) bool from q0 [rad] towards the position targets base + coupling · thumb
        tip (F, 3) [m], (F,) [-], each finger's joints towards `posture` (nq,) [rad] with `posture_weight` (F,)
        [m/rad] (default: none), and, in what these leave free, towards the orientation targets `rotation`
        (F, 3, 3), hand frame. Inactive fingers keep q0 exactly; the thumb's coupling must be 0. No joint ends
        further than `frame_step` [rad] from q0."""
        hand = self.hand
        q = q0.copy()
        n_f = len(hand.fingers)
        pos_err, rot_err = np.zeros(n_f), np.zeros(n_f)
        if not active.any():
            return IKResult(q, np.zeros((n_f, 3)), pos_err, rot_err, 0, True)
        aset = self.active_set(active)
        rows, cols, need, thumb, eye, reg = (
            aset.rows,
            aset.cols,
            aset.need,
            aset.thumb,
            aset.eye,
            aset.reg,
        )
        n_a, n = len(rows), len(cols)
        q0c = q0[cols]
        box_lo = np.maximum(aset.lower, q0c - frame_step)  # joint limits ∩ the per-frame trust region
        box_hi = np.minimum(aset.upper, q0c + frame_step)
        at_lo, at_hi = box_lo + LIMIT_EPS, box_hi - LIMIT_EPS
        c = coupling[rows]
        c_max = float(c.max())
        followers = c_max > 0.0
        weight = np.ones(n_a) if task_weight is None else task_weight[rows].astype(float)
        # The thumb's own target weighs less the more the fingers follow the thumb: THUMB_WEIGHT at coupling 1,
        # 1 at coupling 0 (continuous in k).
        weight[aset.is_thumb] = 1.0 - (1.0 - THUMB_WEIGHT) * c_max
        w3 = weight[aset.row3]
        # Convergence: every task's error within tolerance, the thumb's own target's scaled by its weight² (a
        # thumb target out of reach while the fingers follow the thumb does not hold the IK up).
        scale3 = w3 * w3
        if posture_weight is None:
            pw = None
        else:
            pw = posture_weight[aset.joint_rows]
            if not pw.any():
                pw = None
            else:
                rest = posture[cols]
                pw2 = pw * pw
        # The IK works in the root link's frame (as Pinocchio does): the targets move there once.
        tips = self.tips
        rot_t = tips.r_t.T @ rotation[rows]
        use_o = orientation_weight > 0
        base_a = base[rows] @ tips.r_t + (1.0 - c)[:, None] * tips.origin  # e_root = base_a + c p_thumb − p_f
        wc = (weight * c)[:, None, None]  # (A, 1, 1)
        tol2 = tolerance * tolerance
        best, best_q, mu = np.inf, q, 1.0
        iterations = secondary = 0
        qc = q0c
        while True:
            pos, rot = tips.root_poses(q, need)  # the Jacobians only once the iteration steps from q
            e_p = (base_a + c[:, None] * pos[thumb]) - pos[:n_a]
            ew = w3 * e_p.ravel()
            sq = ew * ew
            cost = float(sq.sum())
            within = float((sq * scale3).reshape(-1, 3).sum(axis=1).max()) < tol2
            if pw is not None:
                e_r = pw * (rest - qc)
                c_r = float(e_r @ e_r)
                cost += c_r
                within = within and c_r < tol2
            if cost < best or within:  # accepted (inside the tolerance, the orientation step may cost position)
                stalled = cost > STALL * best
                best, best_q, best_qc, state = cost, q, qc, (pos, rot, e_p, ew, within)
                jsel = None
                if pw is not None:
                    best_er = e_r
                mu = max(mu / 3.0, 1.0)
                if secondary >= SECONDARY_ITERATIONS if within else stalled:
                    break
            else:  # rejected: back to the best point, more damping (Levenberg–Marquardt)
                q, qc = best_q, best_qc  # (jsel is still the best point's: the step was from there)
                pos, rot, e_p, ew, within = state
                if pw is not None:
                    e_r = best_er
                cost = best
                mu *= 8.0
                if mu > MAX_DAMPING_GROWTH:
                    break
            if iterations >= max_iterations:
                break
            if jsel is None:  # (the pinocchio.Data holds the forward kinematics of q: the last evaluation's)
                jsel = tips.root_jacobians(cols)
            aw3 = weight[:, None, None] * jsel[:n_a, :3]  # (A, 3, n) weighted task Jacobians
            if followers:
                aw3 -= wc * jsel[thumb, :3]  # d(p_f − c_f p_thumb)/dq
            aw = aw_all = aw3.reshape(-1, n)
            lam = mu * (0.5 * cost + damping) + 1e-12  # Sugihara: E + w̄, raised after a rejected step
            orient = use_o and mu <= 1.0  # after a rejected step, a pure position step
            if orient:
                jo0 = jo = jsel[:n_a, 3:].reshape(-1, n)  # (3A, n), a copy (fancy indexing)
                e_o = _vee_skew(rot_t @ rot[:n_a].transpose(0, 2, 1)).ravel()
            grad = aw.T @ ew
            ata = aw.T @ aw
            if pw is not None:
                grad += pw * e_r
                ata.flat[:: n + 1] += pw2
            # Active set: joints at the box that the gradient pushes outwards are held there from the start; a
            # joint that a step would take out of the box stops at the box, and the rest is solved again.
            frozen = ((qc <= at_lo) & (grad < 0.0)) | ((qc >= at_hi) & (grad > 0.0))
            fixed = np.zeros(n)  # the frozen joints' steps onto the box
            changed = frozen.any()
            for _ in range(4):
                if changed:
                    free = ~frozen
                    aw = aw_all * free
                    if orient:
                        jo = jo0 * free
                    grad = aw.T @ (ew - aw_all @ fixed)
                    ata = aw.T @ aw
                    if pw is not None:
                        grad += free * pw * (e_r - pw * fixed)
                        ata.flat[:: n + 1] += free * pw2
                dq, null = _spd_solve_with_projector(ata + lam * eye, grad, ata, eye)
                dq += fixed
                if orient:
                    # The orientation in the damped null space of the position (and posture) tasks.
                    if changed:
                        null[:, frozen] = 0.0
                    jon = jo @ null
                    z = _spd_solve(jon.T @ jon + reg, jon.T @ (e_o - jo0 @ dq))
                    d2 = orientation_weight * (null @ z)
                    peak = np.abs(d2).max()
                    if peak > SECONDARY_MAX_STEP:
                        d2 *= SECONDARY_MAX_STEP / peak
                    dq += d2
                reach = qc + dq
                outward = (reach < box_lo) | (reach > box_hi)
                if not outward.any():
                    break
                changed = True
                frozen = frozen | outward
                fixed = np.where(outward, np.minimum(np.maximum(reach, box_lo), box_hi) - qc, fixed)
            if within:  # every task holds: at most SECONDARY_ITERATIONS more for the orientation, while it moves
                if not use_o or np.abs(dq).max() < SECONDARY_TOLERANCE:
                    break
                secondary += 1
            peak = np.abs(dq).max()
            if peak > MAX_STEP:
                dq *= MAX_STEP / peak
            iterations += 1
            q = q.copy()
            qc = np.minimum(np.maximum(qc + dq, box_lo), box_hi)
            q[cols] = qc
        q = best_q
        pos, rot, e_p, _, within = state
        pos_err[rows] = np.sqrt((e_p * e_p).sum(axis=1))
        rot_err[rows] = _angle_between(rot_t, rot[:n_a])
        target = base + coupling[:, None] * tips.to_hand(pos[thumb])
        return IKResult(q, target, pos_err, rot_err, iterations, bool(within))
