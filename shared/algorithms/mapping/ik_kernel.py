"""The fingertip IK's iteration (`ik.py` documents the method), compiled with Numba.

Written in numpy this solve was a few hundred small array operations a frame, each costing microseconds of
dispatch for a handful of floats: ~1 ms a frame, the command path's bottleneck at 1 kHz. Here the same steps run
as loops over the active fingers and joints, on the forward kinematics and Jacobians of `tree_kernel`. No
fast-math: every process computes the same IEEE operations in the same order, so replays are exact.

`solve(problem, settings)` takes the frame's terms lowered into one `ik_terms.IKProblem` and the solver's
`ik_terms.IKSettings` (from Python, through `solve_from_python`, which hands them over as plain tuples: Numba's
dispatcher types a plain tuple in C, a named one in Python, ~15 µs a frame for this one). Inside, one small
function per step of the method: the active set (`_active_set`), the frame's tasks on it (`_frame_tasks`), the
evaluation of a point (`_evaluate`), the acceptance test (`_judge`), the linearization at the best point
(`_linearize`), the box-constrained damped least-squares step (`_box_step`: `_position_step`, then
`_orientation_step`, the secondary task in the position tasks' null space), the end of the secondary iterations
(`_secondary_done`), the step taken (`_take_step`) and the residuals (`_residuals`). The steps are inlined
into `solve` (`inline="always"`, Numba's IR inlining: the same operations in the same order): called as separate
functions, their named tuples of arrays cost ~10 µs a frame in argument passing and reference counts.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from shared.algorithms.mapping.ik_terms import (
    FingerJoints,
    FingertipOrientations,
    FingertipPositions,
    HandFrame,
    IKProblem,
    IKSettings,
    JointLimits,
    PostureTask,
    ThumbCoupling,
)
from shared.models.hands.spd_kernel import cholesky_solve
from shared.models.hands.tree import Joints, KinematicTree, TipFrames
from shared.models.hands.tree_kernel import JIT, forward, tip_jacobian, tip_pose


@njit(**JIT)
def _gram(a, e, grad, ata):
    """grad += aᵀ e, ata += aᵀ a, for a (rows, n): row by row, as axpys over contiguous rows (vectorized, each
    entry summed over the rows in order)."""
    rows, n = a.shape
    for r in range(rows):
        er = e[r]
        for j in range(n):
            arj = a[r, j]
            grad[j] += arj * er
            if arj != 0.0:
                for k in range(n):
                    ata[j, k] += arj * a[r, k]


class ActiveSet(NamedTuple):
    """The frame's active fingers and the joints they move: the IK's rows and columns."""

    rows: np.ndarray  # (A,) int64 the active fingers, hand order
    cols: np.ndarray  # (n,) int64 their actuated joints, finger by finger
    joint_rows: np.ndarray  # (n,) int64 the finger each of those joints moves
    thumb_row: int  # the thumb's index in `rows`, −1 if the thumb is not active
    need: np.ndarray  # (R,) int64 the tips evaluated: the active fingers, then the thumb if it is not among them
    thumb_need: int  # the thumb's index in `need`


class FrameTasks(NamedTuple):
    """The frame's tasks on the active set, in the root link's frame: the box, the row weights, the posture's rows,
    the targets."""

    qc0: np.ndarray  # (n,) [rad] the active joints at q0
    box_lo: np.ndarray  # (n,) [rad] the limits and the frame step's box, lower
    box_hi: np.ndarray  # (n,) [rad] upper
    coupling: np.ndarray  # (A,) [-] each active finger's c
    weight: np.ndarray  # (A,) [-] each active finger's position weight (the thumb's lowered while followed)
    followers: bool  # some active finger follows the thumb
    row_weight: np.ndarray  # (3A,) [-] the position rows' weights
    row_scale: np.ndarray  # (3A,) [-] their squares: the tolerance test's scale
    pw: np.ndarray  # (n,) [m/rad] each active joint's posture weight
    pw2: np.ndarray  # (n,) its square
    rest: np.ndarray  # (n,) [rad] each active joint's posture
    use_posture: bool  # some posture weight is not 0
    base_root: np.ndarray  # (A, 3) [m] e_root = base_root + c p_thumb − p_f
    rot_target: np.ndarray  # (A, 3, 3) the orientation targets, r_tᵀ rotation


class Point(NamedTuple):
    """A point of the iteration: the joints, the tips evaluated there and the task errors."""

    q: np.ndarray  # (nq,) [rad]
    qc: np.ndarray  # (n,) [rad] the active joints
    pos: np.ndarray  # (R, 3) [m] the tips `need`
    rot: np.ndarray  # (R, 3, 3)
    e_p: np.ndarray  # (A, 3) [m] position errors
    ew: np.ndarray  # (3A,) [m] weighted position errors
    e_r: np.ndarray  # (n,) [m] weighted posture errors


class Linearization(NamedTuple):
    """The tasks linearized at the best point: weighted position Jacobian, orientation Jacobian and error, the
    normal equations' gradient and Gram matrix."""

    aw: np.ndarray  # (3A, n) [m/rad] W (J_f − c_f J_thumb) on the active joints
    jo: np.ndarray  # (3A, n) [rad/rad] the tips' angular Jacobians
    e_o: np.ndarray  # (3A,) [-] sin(θ)·axis of each tip's rotation error
    grad: np.ndarray  # (n,) [m] aᵀ e (+ posture)
    ata: np.ndarray  # (n, n) [m²/rad²] aᵀ a (+ posture)
    jac: np.ndarray  # (6, nq) scratch: one tip's Jacobian


@njit(inline="always", **JIT)
def _active_set(active, fingers, thumb):
    """The active fingers' rows and joints (`ActiveSet`), and the tips the cost needs (the thumb's always)."""
    n_f = len(active)
    n_a = 0
    for f in range(n_f):
        if active[f]:
            n_a += 1
    start, finger_cols = fingers.start, fingers.cols
    rows = np.empty(n_a, dtype=np.int64)
    n = 0
    a = 0
    for f in range(n_f):
        if active[f]:
            rows[a] = f
            a += 1
            n += start[f + 1] - start[f]
    cols = np.empty(n, dtype=np.int64)
    joint_rows = np.empty(n, dtype=np.int64)
    i = 0
    thumb_row = -1
    for a in range(n_a):
        f = rows[a]
        if f == thumb:
            thumb_row = a
        for g in range(start[f], start[f + 1]):
            cols[i] = finger_cols[g]
            joint_rows[i] = f
            i += 1
    n_need = n_a if thumb_row >= 0 else n_a + 1
    need = np.empty(n_need, dtype=np.int64)
    need[:n_a] = rows
    thumb_need = thumb_row
    if thumb_row < 0:
        need[n_a] = thumb
        thumb_need = n_a
    return ActiveSet(rows, cols, joint_rows, thumb_row, need, thumb_need)


@njit(inline="always", **JIT)
def _frame_tasks(problem, act, thumb_weight):
    """The frame's tasks on the active set (`FrameTasks`): the box of limits and frame step around q0, the
    position rows' weights, the posture's rows, the targets moved into the root link's frame."""
    # The fields read in the loops, taken out of their tuples once.
    q0, lower, upper, frame_step = problem.q0, problem.limits.lower, problem.limits.upper, problem.limits.frame_step
    base, task_weight, coupling = problem.positions.base, problem.positions.weight, problem.coupling.coupling
    rotation, posture, posture_weight = problem.orientations.rotation, problem.posture.posture, problem.posture.weight
    r_t, origin = problem.frame.rotation, problem.frame.origin
    joint_rows = act.joint_rows
    rows, cols = act.rows, act.cols
    n_a, n = len(rows), len(cols)
    qc0 = np.empty(n)
    box_lo = np.empty(n)
    box_hi = np.empty(n)
    for i in range(n):
        qc0[i] = q0[cols[i]]
        box_lo[i] = max(lower[cols[i]], qc0[i] - frame_step)
        box_hi[i] = min(upper[cols[i]], qc0[i] + frame_step)
    c = np.empty(n_a)
    weight = np.empty(n_a)
    c_max = -np.inf
    for a in range(n_a):
        c[a] = coupling[rows[a]]
        weight[a] = task_weight[rows[a]]
        c_max = max(c_max, c[a])
    if act.thumb_row >= 0:
        weight[act.thumb_row] = 1.0 - (1.0 - thumb_weight) * c_max
    followers = c_max > 0.0
    row_weight = np.empty(3 * n_a)
    row_scale = np.empty(3 * n_a)
    for a in range(n_a):
        for d in range(3):
            row_weight[3 * a + d] = weight[a]
            row_scale[3 * a + d] = weight[a] * weight[a]
    pw = np.zeros(n)
    pw2 = np.zeros(n)
    rest = np.zeros(n)
    use_posture = False
    for i in range(n):
        pw[i] = posture_weight[joint_rows[i]]
        if pw[i] != 0.0:
            use_posture = True
    if use_posture:
        for i in range(n):
            rest[i] = posture[cols[i]]
            pw2[i] = pw[i] * pw[i]
    base_root = np.empty((n_a, 3))
    rot_target = np.empty((n_a, 3, 3))
    for a in range(n_a):
        f = rows[a]
        for d in range(3):
            s = 0.0
            for e in range(3):
                s += base[f, e] * r_t[e, d]
            base_root[a, d] = s + (1.0 - c[a]) * origin[d]
            for col in range(3):
                t = 0.0
                for e in range(3):
                    t += r_t[e, d] * rotation[f, e, col]
                rot_target[a, d, col] = t
    return FrameTasks(qc0, box_lo, box_hi, c, weight, followers, row_weight, row_scale, pw, pw2, rest, use_posture,
                      base_root, rot_target)  # fmt: skip


@njit(inline="always", **JIT)
def _point(q, qc, n_need, n_a):
    """A point at (q, qc) with its buffers (the posture errors 0 until evaluated with a posture)."""
    return Point(q, qc, np.empty((n_need, 3)), np.empty((n_need, 3, 3)), np.empty((n_a, 3)), np.empty(3 * n_a),
                 np.zeros(len(qc)))  # fmt: skip


@njit(inline="always", **JIT)
def _keep(src, dst):
    """dst ← src, every array of the point."""
    dst.q[:], dst.qc[:], dst.pos[:], dst.rot[:] = src.q, src.qc, src.pos, src.rot
    dst.e_p[:], dst.ew[:], dst.e_r[:] = src.e_p, src.ew, src.e_r


@njit(inline="always", **JIT)
def _evaluate(tree, act, tasks, tolerance2, o_rot, o_pos, point):
    """The tips `need` at point.q into point.pos, point.rot; the task errors into point.e_p, ew, e_r; returns
    (cost, within): the weighted squared error [m²] and whether every task is within tolerance."""
    joints, tips = tree.joints, tree.tips
    forward(joints.parent, joints.rotation, joints.position, joints.axis, joints.source, joints.mult, joints.offset,
            point.q, o_rot, o_pos)  # fmt: skip
    need, pos, rot = act.need, point.pos, point.rot
    for r in range(len(need)):
        tip_pose(tips.joint, tips.rotation, tips.position, o_rot, o_pos, need[r], rot[r], pos[r])
    base, coupling, row_weight, row_scale = tasks.base_root, tasks.coupling, tasks.row_weight, tasks.row_scale
    e_p, ew = point.e_p, point.ew
    thumb_need = act.thumb_need
    cost, worst = 0.0, 0.0
    for a in range(len(act.rows)):
        scaled = 0.0
        for d in range(3):
            e = base[a, d] + coupling[a] * pos[thumb_need, d] - pos[a, d]
            e_p[a, d] = e
            w = row_weight[3 * a + d] * e
            ew[3 * a + d] = w
            cost += w * w
            scaled += w * w * row_scale[3 * a + d]
        worst = max(worst, scaled)
    within = worst < tolerance2
    if tasks.use_posture:
        qc, pw, posture, e_r = point.qc, tasks.pw, tasks.rest, point.e_r
        c_r = 0.0
        for i in range(len(qc)):
            e = pw[i] * (posture[i] - qc[i])
            e_r[i] = e
            c_r += e * e
        cost += c_r
        within = within and c_r < tolerance2
    return cost, within


@njit(inline="always", **JIT)
def _orientation_cost(tasks, point, n_a):
    """Σ |sin θ · axis|² of the active tips' rotation errors at the evaluated point (as `_linearize`'s e_o)."""
    rot_target, rot = tasks.rot_target, point.rot
    total = 0.0
    for a in range(n_a):
        m = rot_target[a] @ rot[a].T
        x, y, z = 0.5 * (m[2, 1] - m[1, 2]), 0.5 * (m[0, 2] - m[2, 0]), 0.5 * (m[1, 0] - m[0, 1])
        total += x * x + y * y + z * z
    return total


@njit(inline="always", **JIT)
def _judge(cost, within, best_cost, best_within, turned, mu, secondary, settings):
    """Levenberg–Marquardt's test of an evaluated point: (accepted, stop, μ). Where every task already holds (the
    best point and this one within the tolerance), accepted if the orientation error is lower by more than the
    stall's share (`turned`: the secondary task's turn, the position's error below the tolerance either way);
    elsewhere if it lowers the cost or brings every task within the tolerance; then μ / 3, and the frame stops
    there once the secondary
    iterations are spent (every task holding) or the step stalled. Rejected: μ × 8, and the frame stops once μ
    has grown past `max_damping_growth`. (Were any point within the tolerance accepted, position steps and the
    orientation's null-space steps, bent by the box, could undo each other frame after frame: a static input's
    command would creep to a joint limit and spring back, or cycle at the velocity limit's edge.)"""
    if turned if within and best_within else cost < best_cost or within:
        stalled = cost > settings.stall * best_cost
        mu = max(mu / 3.0, 1.0)
        return True, ((settings.secondary_iterations <= secondary) if within else stalled), mu
    mu *= 8.0
    return False, mu > settings.max_damping_growth, mu


@njit(inline="always", **JIT)
def _linearize(tree, act, tasks, thumb, best, orient, o_rot, o_pos, lin):
    """The tasks linearized at the best point (o_rot, o_pos its joint frames) into `lin`: the weighted position
    Jacobian (J_f − c_f J_thumb), with `orient` the angular Jacobians and rotation errors, and the normal
    equations (plus the posture's diagonal)."""
    joints, tip_joint = tree.joints, tree.tips.joint
    parent, axis, source, mult = joints.parent, joints.axis, joints.source, joints.mult
    cols, need, weight, c = act.cols, act.need, tasks.weight, tasks.coupling
    best_pos, best_rot, rot_target = best.pos, best.rot, tasks.rot_target
    aw, jo, e_o, jac = lin.aw, lin.jo, lin.e_o, lin.jac
    n_a, n = len(act.rows), len(cols)
    for a in range(n_a):
        f = need[a]
        tip_jacobian(parent, axis, source, mult, tip_joint, o_rot, o_pos, f, best_pos[a], jac)
        for d in range(3):
            for i in range(n):
                aw[3 * a + d, i] = weight[a] * jac[d, cols[i]]
                jo[3 * a + d, i] = jac[3 + d, cols[i]]
    if tasks.followers:
        tip_jacobian(parent, axis, source, mult, tip_joint, o_rot, o_pos, thumb, best_pos[act.thumb_need], jac)
        for a in range(n_a):
            cw = weight[a] * c[a]
            for d in range(3):
                for i in range(n):
                    aw[3 * a + d, i] -= cw * jac[d, cols[i]]
    if orient:  # sin(θ)·axis of each tip's rotation error, target · reachedᵀ
        for a in range(n_a):
            m = rot_target[a] @ best_rot[a].T
            e_o[3 * a] = 0.5 * (m[2, 1] - m[1, 2])
            e_o[3 * a + 1] = 0.5 * (m[0, 2] - m[2, 0])
            e_o[3 * a + 2] = 0.5 * (m[1, 0] - m[0, 1])
    grad, ata = lin.grad, lin.ata
    grad[:] = 0.0
    ata[:] = 0.0
    _gram(aw, best.ew, grad, ata)
    if tasks.use_posture:
        pw, pw2, e_r = tasks.pw, tasks.pw2, best.e_r
        for j in range(n):
            grad[j] += pw[j] * e_r[j]
            ata[j, j] += pw2[j]


@njit(inline="always", **JIT)
def _position_step(lin, ew, e_r, tasks, orient, frozen, any_frozen, fixed, lam):
    """The damped least-squares step of the position (and posture) tasks: (dq (n,), sol). The joints not `frozen`
    solve (AᵀA + λI) dq = Aᵀe, the frozen ones take `fixed`; with `orient`, sol's columns 1.. hold h⁻¹ AᵀA, of
    which the orientation step takes its damped null-space projector."""
    aw_all, grad_all, ata_all = lin.aw, lin.grad, lin.ata
    n = len(fixed)
    rows = aw_all.shape[0]
    if any_frozen:
        aw = aw_all.copy()
        for i in range(rows):
            for j in range(n):
                if frozen[j]:
                    aw[i, j] = 0.0
        resid = ew.copy()
        for i in range(rows):
            s = 0.0
            for j in range(n):
                s += aw_all[i, j] * fixed[j]
            resid[i] -= s
        grad = np.zeros(n)
        ata = np.zeros((n, n))
        _gram(aw, resid, grad, ata)  # the frozen columns of aw are 0: so are their rows and columns here
        if tasks.use_posture:
            pw, pw2 = tasks.pw, tasks.pw2
            for j in range(n):
                if not frozen[j]:
                    grad[j] += pw[j] * (e_r[j] - pw[j] * fixed[j])
                    ata[j, j] += pw2[j]
    else:
        grad, ata = grad_all, ata_all
    # h⁻¹ [grad, ata]: the step and, for the orientation step only, the damped null-space projector I − h⁻¹ ata.
    width = n + 1 if orient else 1
    rhs = np.empty((n, width))
    h = ata.copy()
    for j in range(n):
        h[j, j] += lam
        rhs[j, 0] = grad[j]
        for k in range(width - 1):
            rhs[j, k + 1] = ata[j, k]
    sol = cholesky_solve(h, rhs)
    dq = np.empty(n)
    for j in range(n):
        dq[j] = sol[j, 0] + fixed[j]
    return dq, sol


@njit(inline="always", **JIT)
def _orientation_step(lin, sol, dq, frozen, any_frozen, orientation_weight, reg, max_step):
    """The secondary task: dq += the orientation step in the damped null space I − h⁻¹ AᵀA of the position tasks
    (`sol` of `_position_step`), frozen joints held, capped at `max_step` [rad]."""
    jo0, e_o = lin.jo, lin.e_o
    n = len(dq)
    rows = jo0.shape[0]
    null = np.empty((n, n))
    for j in range(n):
        for k in range(n):
            null[j, k] = 0.0 if frozen[k] and any_frozen else (1.0 if j == k else 0.0) - sol[j, k + 1]
    jo = jo0.copy()
    if any_frozen:
        for i in range(rows):
            for j in range(n):
                if frozen[j]:
                    jo[i, j] = 0.0
    jon = jo @ null
    resid = e_o - jo0 @ dq
    z = cholesky_solve(jon.T @ jon + reg, (jon.T @ resid).reshape(n, 1))
    d2 = orientation_weight * (null @ z)[:, 0]
    peak = np.abs(d2).max()
    if peak > max_step:
        d2 *= max_step / peak
    dq += d2


@njit(inline="always", **JIT)
def _box_step(lin, best, tasks, lam, orient, orientation_weight, reg, settings, frozen, fixed):
    """The step (n,) from the best point within the box, by active set: joints at the box pushed outwards held
    from the start; a joint a step would take out of the box stops there and the rest is solved again
    (`active_set_passes` solves at most)."""
    box_lo, box_hi, qc, grad = tasks.box_lo, tasks.box_hi, best.qc, lin.grad
    limit_eps = settings.limit_eps
    n = len(fixed)
    any_frozen = False
    for i in range(n):
        frozen[i] = (qc[i] <= box_lo[i] + limit_eps and grad[i] < 0.0) or (
            qc[i] >= box_hi[i] - limit_eps and grad[i] > 0.0
        )
        any_frozen = any_frozen or frozen[i]
        fixed[i] = 0.0
    dq = fixed
    for _ in range(settings.active_set_passes):
        dq, sol = _position_step(lin, best.ew, best.e_r, tasks, orient, frozen, any_frozen, fixed, lam)
        if orient:
            _orientation_step(lin, sol, dq, frozen, any_frozen, orientation_weight, reg, settings.secondary_max_step)
        outward = False
        for i in range(n):
            reach = qc[i] + dq[i]
            if reach < box_lo[i] or reach > box_hi[i]:
                outward = True
                frozen[i] = True
                fixed[i] = min(max(reach, box_lo[i]), box_hi[i]) - qc[i]
        if not outward:
            break
        any_frozen = True
    return dq


@njit(inline="always", **JIT)
def _secondary_done(peak, use_orientation, secondary_tolerance):
    """Once every task holds, whether the frame ends before the step of largest joint change `peak` [rad]: no
    orientation is asked, or its step has become smaller than `secondary_tolerance` [rad]."""
    return not use_orientation or peak < secondary_tolerance


@njit(inline="always", **JIT)
def _take_step(best, act, tasks, dq, peak, max_step, point):
    """point ← the best point moved by dq, capped at `max_step` [rad] (the trust region), projected into the box."""
    if peak > max_step:
        dq *= max_step / peak
    q, qc, best_qc = point.q, point.qc, best.qc
    q[:] = best.q
    cols, box_lo, box_hi = act.cols, tasks.box_lo, tasks.box_hi
    for i in range(len(cols)):
        qc[i] = min(max(best_qc[i] + dq[i], box_lo[i]), box_hi[i])
        q[cols[i]] = qc[i]


@njit(inline="always", **JIT)
def _residuals(problem, act, tasks, best):
    """(target (F, 3) [m], position error (F,) [m], orientation error (F,) [rad]) at the best point, hand frame:
    the position targets it met (base + c · the thumb tip reached) and each active finger's residuals."""
    n_f = len(problem.positions.active)
    r_t, origin = problem.frame.rotation, problem.frame.origin
    rows, e_p, rot, pos, rot_target, thumb_need = (
        act.rows,
        best.e_p,
        best.rot,
        best.pos,
        tasks.rot_target,
        act.thumb_need,
    )
    pos_err, rot_err = np.zeros(n_f), np.zeros(n_f)
    for a in range(len(rows)):
        f = rows[a]
        pos_err[f] = math.sqrt(e_p[a, 0] ** 2 + e_p[a, 1] ** 2 + e_p[a, 2] ** 2)
        cos = ((rot_target[a] * rot[a]).sum() - 1.0) / 2.0
        rot_err[f] = math.acos(min(max(cos, -1.0), 1.0))
    thumb_tip = np.empty(3)
    for d in range(3):  # the thumb tip in the hand frame: (p − origin) r_tᵀ
        thumb_tip[d] = 0.0
    for d in range(3):
        for e in range(3):
            thumb_tip[d] += (pos[thumb_need, e] - origin[e]) * r_t[d, e]
    base, coupling = problem.positions.base, problem.coupling.coupling
    target = np.empty((n_f, 3))
    for f in range(n_f):
        for d in range(3):
            target[f, d] = base[f, d] + coupling[f] * thumb_tip[d]
    return target, pos_err, rot_err


@njit(inline="always", **JIT)
def solve(problem, settings):
    """One frame's IK (`ik_terms.IKProblem`, `ik_terms.IKSettings`); returns (q (nq,), target (F, 3),
    position_error (F,), orientation_error (F,), iterations, converged), as `FingertipIK.solve`, hand frame.

    Levenberg–Marquardt from q0: evaluate a point; accept it or go back to the best with more damping
    (`_judge`); from the best point, a box-constrained damped step (`_box_step`), capped at `max_step`."""
    q0, tree, thumb = problem.q0, problem.tree, problem.coupling.thumb
    act = _active_set(problem.positions.active, problem.fingers, thumb)
    tasks = _frame_tasks(problem, act, settings.thumb_weight)
    n_a, n, n_need = len(act.rows), len(act.cols), len(act.need)
    tolerance2 = settings.tolerance * settings.tolerance
    orientation_weight = problem.orientations.weight
    use_orientation = orientation_weight > 0.0
    reg = settings.secondary_damping * np.eye(n)
    n_joints = len(tree.joints.parent)
    o_rot = np.empty((n_joints, 3, 3))
    o_pos = np.empty((n_joints, 3))
    point = _point(q0.copy(), tasks.qc0.copy(), n_need, n_a)
    best = _point(q0.copy(), tasks.qc0.copy(), n_need, n_a)
    lin = Linearization(np.empty((3 * n_a, n)), np.empty((3 * n_a, n)), np.empty(3 * n_a), np.empty(n),
                        np.empty((n, n)), np.empty((6, len(q0))))  # fmt: skip
    frozen = np.zeros(n, dtype=np.bool_)
    fixed = np.zeros(n)

    best_cost, best_within, mu = np.inf, False, 1.0
    best_turn = np.inf  # the best point's `_orientation_cost`, where the orientation is asked and every task holds
    iterations = secondary = 0
    have_lin = False
    while True:
        cost, within = _evaluate(tree, act, tasks, tolerance2, o_rot, o_pos, point)
        # (only `_judge`'s test between two points within the tolerance reads it, and the best point got there so)
        turn = _orientation_cost(tasks, point, n_a) if use_orientation and within else 0.0
        turned = turn < settings.stall * best_turn  # (a gain under the stall's share is none: a creep, not a turn)
        accepted, stop, mu = _judge(cost, within, best_cost, best_within, turned, mu, secondary, settings)
        if accepted:
            _keep(point, best)
            best_cost, best_within, best_turn = cost, within, turn
            have_lin = False  # the best point's linearization, computed once it steps from there
        if stop or iterations >= settings.max_iterations:
            break
        orient = use_orientation and mu <= 1.0  # after a rejected step, a pure position step
        if not have_lin:  # o_rot/o_pos hold the forward kinematics of the best point: the last evaluation's
            have_lin = True
            _linearize(tree, act, tasks, thumb, best, orient, o_rot, o_pos, lin)
        lam = mu * (0.5 * best_cost + settings.damping) + 1e-12  # Sugihara: E + w̄, raised after a rejected step
        dq = _box_step(lin, best, tasks, lam, orient, orientation_weight, reg, settings, frozen, fixed)
        peak = np.abs(dq).max()
        if best_within:  # every task holds: at most secondary_iterations more for the orientation, while it moves
            if _secondary_done(peak, use_orientation, settings.secondary_tolerance):
                break
            secondary += 1
        _take_step(best, act, tasks, dq, peak, settings.max_step, point)
        iterations += 1

    target, pos_err, rot_err = _residuals(problem, act, tasks, best)
    return best.q, target, pos_err, rot_err, iterations, best_within


@njit(**JIT)
def solve_tuples(problem, settings):
    """`solve` of the problem and settings given as plain tuples in their fields' order (`solve_from_python`),
    named again here, where naming costs nothing."""
    (joints, tips), fingers, frame, limits, q0, positions, coupling, orientations, posture = problem
    named = IKProblem(
        KinematicTree(Joints(*joints), TipFrames(*tips)),
        FingerJoints(*fingers),
        HandFrame(*frame),
        JointLimits(*limits),
        q0,
        FingertipPositions(*positions),
        ThumbCoupling(*coupling),
        FingertipOrientations(*orientations),
        PostureTask(*posture),
    )
    return solve(named, IKSettings(*settings))


def solve_from_python(problem: IKProblem, settings: IKSettings) -> tuple:
    """`solve(problem, settings)` called from Python: (q, target, position_error, orientation_error, iterations,
    converged). The named tuples cross into compiled code as plain ones (`solve_tuples`): the dispatcher types
    those in C, ~1 µs, where it types the named ones in Python, ~15 µs."""
    tree = problem.tree
    return solve_tuples(
        (
            (tuple(tree.joints), tuple(tree.tips)),
            tuple(problem.fingers),
            tuple(problem.frame),
            tuple(problem.limits),
            problem.q0,
            tuple(problem.positions),
            tuple(problem.coupling),
            tuple(problem.orientations),
            tuple(problem.posture),
        ),
        tuple(settings),
    )
