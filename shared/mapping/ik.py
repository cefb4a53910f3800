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

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg.lapack import dposv

from shared.hands import HandKinematics
from shared.hands.kinematics import FrameKinematics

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
ACTIVE_SET_PASSES = 4  # [-] damped solves per step at most, each freezing the joints the last took out of the box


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


# The state types below are slotted dataclasses, not NamedTuples: the loop reads their fields a few hundred times a
# frame, and a slot is read several times faster than a NamedTuple field. None is changed after it is built.


@dataclass(slots=True)
class ActiveSet:
    """What depends only on which fingers are active: computed once per set of active fingers."""

    rows: np.ndarray  # (A,) the active fingers (rows of the hand's fingers)
    cols: np.ndarray  # (n,) their joints (actuated indices)
    columns: np.ndarray  # (n,) their Jacobian columns in Pinocchio's order
    lower: np.ndarray  # (n,) [rad] their joint limits
    upper: np.ndarray  # (n,) [rad]
    joint_rows: np.ndarray  # (n,) each joint's finger (a row of the hand's fingers)
    row3: np.ndarray  # (3A,) each position-task row's active finger
    need: list[int]  # the fingers whose tips the IK reads: the active ones, then the thumb if inactive
    need_ids: list[int]  # their tips' Pinocchio frame ids
    thumb: int  # the thumb's row in `need`
    thumb_row: int  # the thumb's row among the active fingers, −1 if it is inactive
    eye: np.ndarray  # (n, n) identity
    reg: np.ndarray  # (n, n) SECONDARY_DAMPING · identity


@dataclass(slots=True)
class IKFrame:
    """One frame's problem, what its iterations share: rows the A active fingers, columns their n joints, every
    position in the root link's frame (where Pinocchio computes; the targets are moved there once per frame)."""

    aset: ActiveSet
    n_active: int  # A
    start: np.ndarray  # (n,) [rad] q0's active joints
    box_lo: np.ndarray  # (n,) [rad] joint limits ∩ [q0 − frame_step, q0 + frame_step]
    box_hi: np.ndarray  # (n,) [rad]
    at_lo: np.ndarray  # (n,) [rad] a joint at or below this is at the box's lower side
    at_hi: np.ndarray  # (n,) [rad] a joint at or above this is at its upper side
    coupling: np.ndarray  # (A, 1) [-] c_f: how far each finger's target follows the thumb tip
    followers: bool  # some finger follows the thumb (some c_f > 0)
    task_weight: np.ndarray  # (A, 1, 1) [-] each position task's weight
    coupled_weight: np.ndarray  # (A, 1, 1) [-] weight · c_f: the weight of the thumb's Jacobian in each task
    row_weight: np.ndarray  # (3A,) [-] the weight of each position-task row
    row_scale: np.ndarray  # (3A,) [-] row_weight²: how each row's squared error counts towards convergence
    posture: np.ndarray | None  # (n,) [rad] the joint map's posture of the active joints; None: no posture task
    posture_weight: np.ndarray | None  # (n,) [m/rad] each active joint's posture-task weight
    posture_weight2: np.ndarray | None  # (n,) [m²/rad²] its square
    base: np.ndarray  # (A, 3) [m] e_f = base_f + c_f p_thumb − p_f
    rotation: np.ndarray  # (A, 3, 3) orientation targets
    damping: float  # [m²] Sugihara's bias damping w̄
    tolerance2: float  # [m²] squared position tolerance
    orientation_weight: float  # [-] gain of the orientation step (0: no orientation task)
    use_orientation: bool


@dataclass(slots=True)
class IKPoint:
    """An evaluated iterate: the tips at q and the tasks' errors there (root link's frame)."""

    q: np.ndarray  # (nq,) [rad]
    qc: np.ndarray  # (n,) [rad] the active joints, q[aset.cols]
    position: np.ndarray  # (R, 3) [m] the tips of aset.need (active fingers, then the thumb if inactive)
    rotation: np.ndarray  # (R, 3, 3)
    position_error: np.ndarray  # (A, 3) [m] e_f
    weighted_error: np.ndarray  # (3A,) [m] the position-task rows' weighted errors
    posture_error: np.ndarray | None  # (n,) [m] posture_weight · (posture − qc); None without a posture task
    cost: float  # [m²] |W e|² + |posture error|²
    within: bool  # every task within tolerance (the thumb's own scaled by its weight²)


@dataclass(slots=True)
class Linearization:
    """The tasks linearized at an `IKPoint`: the damped normal equations of the position and posture tasks and,
    where it acts, the orientation task."""

    jacobian: np.ndarray  # (3A, n) [m/rad] weighted position-task Jacobian, d(c_f p_thumb − p_f)/dq weighted
    gradient: np.ndarray  # (n,) [m²/rad] jacobianᵀ weighted_error (+ the posture task's)
    normal: np.ndarray  # (n, n) [m²/rad²] jacobianᵀ jacobian (+ the posture weights² on the diagonal)
    orientation_jacobian: np.ndarray | None  # (3A, n) [rad/rad] the tips' angular Jacobians; None: no orientation
    orientation_error: np.ndarray | None  # (3A,) [-] sin(θ)·axis of each tip's rotation error


class FingertipIK:
    def __init__(self, hand: HandKinematics, kinematics: FrameKinematics | None = None):
        self.hand = hand
        self.kinematics = kinematics if kinematics is not None else hand.frame_kinematics()
        self.groups = [np.asarray(hand.finger_joint_index[f], dtype=np.intp) for f in hand.fingers]
        self.thumb = hand.fingers.index("thumb")
        self._active_sets: dict[bytes, ActiveSet] = {}

    def active_set(self, active: np.ndarray) -> ActiveSet:
        """The `ActiveSet` of the fingers `active` (F,) bool, computed the first time this set occurs."""
        key = active.tobytes()
        aset = self._active_sets.get(key)
        if aset is None:
            rows = np.flatnonzero(active)
            cols = np.concatenate([self.groups[r] for r in rows])
            need = [int(r) for r in rows]
            if self.thumb not in need:
                need.append(self.thumb)
            eye = np.eye(len(cols))
            kin = self.kinematics
            aset = self._active_sets[key] = ActiveSet(
                rows,
                cols,
                kin.to_pin[cols],
                self.hand.lower[cols],
                self.hand.upper[cols],
                np.repeat(rows, [len(self.groups[r]) for r in rows]),
                np.repeat(np.arange(len(rows)), 3),
                need,
                [kin.tip_ids[r] for r in need],
                need.index(self.thumb),
                int(np.flatnonzero(rows == self.thumb)[0]) if active[self.thumb] else -1,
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
        further than `frame_step` [rad] from q0.

        Levenberg–Marquardt from q0: evaluate a point (`_evaluate`); accept it if it lowers the cost (or every
        task holds), else go back to the best point with μ × 8; from the point, a box-constrained damped step
        (`_linearize`, then `_box_step`'s active-set passes of `_damped_step`), capped at `MAX_STEP`."""
        n_f = len(self.hand.fingers)
        if not active.any():
            return IKResult(q0.copy(), np.zeros((n_f, 3)), np.zeros(n_f), np.zeros(n_f), 0, True)
        frame = self._frame(
            q0, active, base, coupling, rotation, damping, tolerance, orientation_weight, frame_step, posture,
            posture_weight, task_weight,
        )  # fmt: skip
        aset, kinematics = frame.aset, self.kinematics
        cols, box_lo, box_hi = aset.cols, frame.box_lo, frame.box_hi
        best_cost, mu = np.inf, 1.0
        iterations = secondary = 0
        q, qc = q0.copy(), frame.start
        while True:
            point = self._evaluate(frame, q, qc)
            if point.cost < best_cost or point.within:  # accepted (within tolerance, orientation may cost position)
                stalled = point.cost > STALL * best_cost
                best, best_cost = point, point.cost
                lin = None  # the best point's linearization, computed once it steps from there
                mu = max(mu / 3.0, 1.0)
                if secondary >= SECONDARY_ITERATIONS if point.within else stalled:
                    break
            else:  # rejected: back to the best point, more damping (Levenberg–Marquardt)
                point = best  # (`lin` is still the best point's: the step was from there)
                mu *= 8.0
                if mu > MAX_DAMPING_GROWTH:
                    break
            if iterations >= max_iterations:
                break
            orient = frame.use_orientation and mu <= 1.0  # after a rejected step, a pure position step
            if lin is None:  # (the pinocchio.Data holds the forward kinematics of q: the last evaluation's)
                jacobians = kinematics.root_jacobians(aset.need_ids, aset.columns)
                lin = self._linearize(frame, point, jacobians, orient)
            lam = mu * (0.5 * point.cost + frame.damping) + 1e-12  # Sugihara: E + w̄, raised after a rejected step
            dq = self._box_step(frame, point, lin, lam, orient)
            if point.within:  # every task holds: at most SECONDARY_ITERATIONS more for the orientation, while it moves
                if not frame.use_orientation or np.abs(dq).max() < SECONDARY_TOLERANCE:
                    break
                secondary += 1
            peak = np.abs(dq).max()
            if peak > MAX_STEP:
                dq *= MAX_STEP / peak
            iterations += 1
            q = point.q.copy()
            qc = np.minimum(np.maximum(point.qc + dq, box_lo), box_hi)
            q[cols] = qc
        return self._result(frame, best, base, coupling, iterations)

    def _frame(
        self,
        q0: np.ndarray,
        active: np.ndarray,
        base: np.ndarray,
        coupling: np.ndarray,
        rotation: np.ndarray,
        damping: float,
        tolerance: float,
        orientation_weight: float,
        frame_step: float,
        posture: np.ndarray | None,
        posture_weight: np.ndarray | None,
        task_weight: np.ndarray | None,
    ) -> IKFrame:
        """The frame's `IKFrame` from `solve`'s arguments (same units and shapes, hand frame) and the active set."""
        aset = self.active_set(active)
        rows, cols, kin = aset.rows, aset.cols, self.kinematics
        q0c = q0[cols]
        box_lo = np.maximum(aset.lower, q0c - frame_step)  # joint limits ∩ the per-frame trust region
        box_hi = np.minimum(aset.upper, q0c + frame_step)
        c = coupling[rows]
        c_max = float(c.max())
        weight = np.ones(len(rows)) if task_weight is None else task_weight[rows].astype(float)
        # The thumb's own target weighs less the more the fingers follow the thumb: THUMB_WEIGHT at coupling 1,
        # 1 at coupling 0 (continuous in k).
        if aset.thumb_row >= 0:
            weight[aset.thumb_row] = 1.0 - (1.0 - THUMB_WEIGHT) * c_max
        row_weight = weight[aset.row3]
        # Convergence: every task's error within tolerance, the thumb's own target's scaled by its weight² (a
        # thumb target out of reach while the fingers follow the thumb does not hold the IK up).
        rest = pw = pw2 = None
        if posture_weight is not None:
            pw = posture_weight[aset.joint_rows]
            if not pw.any():
                pw = None
            else:
                rest = posture[cols]
                pw2 = pw * pw
        return IKFrame(
            aset,
            len(rows),
            q0c,
            box_lo,
            box_hi,
            box_lo + LIMIT_EPS,
            box_hi - LIMIT_EPS,
            c[:, None],
            c_max > 0.0,
            weight[:, None, None],
            (weight * c)[:, None, None],
            row_weight,
            row_weight * row_weight,
            rest,
            pw,
            pw2,
            base[rows] @ kin.r_t + (1.0 - c)[:, None] * kin.origin,  # e_root = base_a + c p_thumb − p_f
            kin.r_t.T @ rotation[rows],
            damping,
            tolerance * tolerance,
            orientation_weight,
            orientation_weight > 0,
        )

    def _evaluate(self, frame: IKFrame, q: np.ndarray, qc: np.ndarray) -> IKPoint:
        """The tips at q (nq,) [rad] (qc (n,) its active joints) and the tasks' errors and cost there."""
        aset, n_a = frame.aset, frame.n_active
        pos, rot = self.kinematics.root_poses(q, aset.need_ids)  # the Jacobians only once the iteration steps from q
        e_p = (frame.base + frame.coupling * pos[aset.thumb]) - pos[:n_a]
        ew = frame.row_weight * e_p.ravel()
        sq = ew * ew
        cost = float(sq.sum())
        within = float((sq * frame.row_scale).reshape(-1, 3).sum(axis=1).max()) < frame.tolerance2
        e_r = None
        pw = frame.posture_weight
        if pw is not None:
            e_r = pw * (frame.posture - qc)
            c_r = float(e_r @ e_r)
            cost += c_r
            within = within and c_r < frame.tolerance2
        return IKPoint(q, qc, pos, rot, e_p, ew, e_r, cost, within)

    @staticmethod
    def _linearize(frame: IKFrame, point: IKPoint, jacobians: np.ndarray, orient: bool) -> Linearization:
        """The tasks at `point` from the tips' Jacobians there (R, 6, n) [m/rad; rad/rad], the orientation task's
        too if `orient` (the first step from a point whose LM factor μ is 1; a point's later steps, after rejected
        ones, are pure position steps)."""
        aset, n_a = frame.aset, frame.n_active
        n = len(aset.cols)
        weighted = frame.task_weight * jacobians[:n_a, :3]  # (A, 3, n) weighted task Jacobians
        if frame.followers:
            weighted -= frame.coupled_weight * jacobians[aset.thumb, :3]  # d(p_f − c_f p_thumb)/dq
        aw = weighted.reshape(-1, n)
        jo = e_o = None
        if orient:
            jo = jacobians[:n_a, 3:].reshape(-1, n)  # (3A, n), a copy (fancy indexing)
            e_o = _vee_skew(frame.rotation @ point.rotation[:n_a].transpose(0, 2, 1)).ravel()
        grad = aw.T @ point.weighted_error
        ata = aw.T @ aw
        pw = frame.posture_weight
        if pw is not None:
            grad += pw * point.posture_error
            ata.flat[:: n + 1] += frame.posture_weight2
        return Linearization(aw, grad, ata, jo, e_o)

    def _box_step(self, frame: IKFrame, point: IKPoint, lin: Linearization, lam: float, orient: bool) -> np.ndarray:
        """The step dq (n,) [rad] from `point` with damping `lam` [m²], the orientation step too if `orient`, inside
        the box, by active set: joints at the box that the gradient
        pushes outwards are held there from the start; a joint that a step would take out of the box stops at the
        box, and the rest is solved again (at most `ACTIVE_SET_PASSES` solves)."""
        qc, grad, box_lo, box_hi = point.qc, lin.gradient, frame.box_lo, frame.box_hi
        frozen = ((qc <= frame.at_lo) & (grad < 0.0)) | ((qc >= frame.at_hi) & (grad > 0.0))
        fixed = np.zeros(len(qc))  # [rad] the frozen joints' steps onto the box
        changed = frozen.any()
        for _ in range(ACTIVE_SET_PASSES):
            dq = self._damped_step(frame, point, lin, lam, orient, frozen if changed else None, fixed)
            reach = qc + dq
            outward = (reach < box_lo) | (reach > box_hi)
            if not outward.any():
                break
            changed = True
            frozen = frozen | outward
            fixed = np.where(outward, np.minimum(np.maximum(reach, box_lo), box_hi) - qc, fixed)
        return dq

    @staticmethod
    def _damped_step(
        frame: IKFrame,
        point: IKPoint,
        lin: Linearization,
        lam: float,
        orient: bool,
        frozen: np.ndarray | None,
        fixed: np.ndarray,
    ) -> np.ndarray:
        """One damped least-squares step dq (n,) [rad], damping `lam` [m²], of the joints not `frozen` (n,) bool
        (None: every joint free), the frozen ones taking their steps `fixed` (n,) [rad] onto the box; plus, if
        `orient`, the orientation step in the damped null space of the position (and posture) tasks over the free
        joints, at most `SECONDARY_MAX_STEP` per joint."""
        eye, jo0 = frame.aset.eye, lin.orientation_jacobian if orient else None
        if frozen is None:
            grad, ata, jo = lin.gradient, lin.normal, jo0
        else:  # the frozen joints' columns out, their steps onto the box taken
            free = ~frozen
            aw_all, pw = lin.jacobian, frame.posture_weight
            aw = aw_all * free
            grad = aw.T @ (point.weighted_error - aw_all @ fixed)
            ata = aw.T @ aw
            if pw is not None:
                grad += free * pw * (point.posture_error - pw * fixed)
                ata.flat[:: len(free) + 1] += free * frame.posture_weight2
            jo = None if jo0 is None else jo0 * free
        dq, null = _spd_solve_with_projector(ata + lam * eye, grad, ata, eye)
        dq += fixed
        if jo is not None:
            if frozen is not None:
                null[:, frozen] = 0.0
            jon = jo @ null
            z = _spd_solve(jon.T @ jon + frame.aset.reg, jon.T @ (lin.orientation_error - jo0 @ dq))
            d2 = frame.orientation_weight * (null @ z)
            peak = np.abs(d2).max()
            if peak > SECONDARY_MAX_STEP:
                d2 *= SECONDARY_MAX_STEP / peak
            dq += d2
        return dq

    def _result(
        self, frame: IKFrame, best: IKPoint, base: np.ndarray, coupling: np.ndarray, iterations: int
    ) -> IKResult:
        """The `IKResult` of the best point: its residuals, and the position targets it met, hand frame."""
        aset, n_a = frame.aset, frame.n_active
        n_f = len(self.hand.fingers)
        pos_err, rot_err = np.zeros(n_f), np.zeros(n_f)
        e_p = best.position_error
        pos_err[aset.rows] = np.sqrt((e_p * e_p).sum(axis=1))
        rot_err[aset.rows] = _angle_between(frame.rotation, best.rotation[:n_a])
        target = base + coupling[:, None] * self.kinematics.to_hand(best.position[aset.thumb])
        return IKResult(best.q, target, pos_err, rot_err, iterations, bool(best.within))
