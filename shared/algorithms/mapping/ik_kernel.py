"""The fingertip IK's iteration (`ik.py` documents the method), compiled with Numba.

Written in numpy this solve was a few hundred small array operations a frame, each costing microseconds of
dispatch for a handful of floats: ~1 ms a frame, the command path's bottleneck at 1 kHz. Here the same steps run
as loops over the active fingers and joints, on the forward kinematics and Jacobians of `tree_kernel`. No
fast-math: every process computes the same IEEE operations in the same order, so replays are exact.

`solve` takes the hand's `KinematicTree` arrays, its finger groups (`group_cols[group_start[f]:group_start[f+1]]`
the actuated joints moving finger f) and limits, the hand frame (r_t root→hand rotation, origin), the thumb's
row, the constants of `ik.py` (in `IK_CONSTANTS` order) and the frame's problem; see `FingertipIK.solve`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shared.models.hands.tree_kernel import JIT, forward, tip_jacobian, tip_pose

PIVOT_FLOOR = 1e-12  # [-] a failed Cholesky factorization retries with the diagonal raised by this × its largest


@njit(**JIT)
def _cholesky_solve(h, b):
    """h⁻¹ b for a symmetric positive definite h (n, n), b (n, m). A pivot that is not positive (h is SPD by
    construction: a Gram matrix plus a positive damping, so only round-off or a non-finite input does this)
    restarts the factorization with the diagonal raised by `PIVOT_FLOOR` × its largest entry."""
    n = h.shape[0]
    low = np.zeros((n, n))
    shift = 0.0
    i = 0
    while i < n:
        restart = False
        for j in range(i + 1):
            s = h[i, j] + (shift if i == j else 0.0)
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                if not s > 0.0:
                    restart = True
                    break
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
        if restart:
            top = 0.0
            for d in range(n):
                top = max(top, abs(h[d, d]))
            shift = max(2.0 * shift, PIVOT_FLOOR * max(top, 1.0))
            i = 0
            continue
        i += 1
    # The substitutions row by row: each row update is an axpy over the right-hand sides, which the compiler
    # vectorizes without reordering any sum (no fast-math needed).
    x = b.copy()
    m = x.shape[1]
    for i in range(n):
        for k in range(i):
            f = low[i, k]
            for c in range(m):
                x[i, c] -= f * x[k, c]
        d = low[i, i]
        for c in range(m):
            x[i, c] /= d
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            f = low[k, i]
            for c in range(m):
                x[i, c] -= f * x[k, c]
        d = low[i, i]
        for c in range(m):
            x[i, c] /= d
    return x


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


@njit(**JIT)
def _evaluate(tree_a, tree_b, q, qc, need, n_active, thumb_need, base, coupling, row_weight, row_scale, posture,
              pw, has_posture, tolerance2, o_rot, o_pos, pos, rot, e_p, ew, e_r):  # fmt: skip
    """The tips `need` at q into pos (R, 3), rot (R, 3, 3); the task errors into e_p (A, 3), ew (3A,), e_r (n,);
    returns (cost, within)."""
    parent, rotation, position, axis, source, mult, offset = tree_a
    tip_joint, tip_rotation, tip_position = tree_b
    forward(parent, rotation, position, axis, source, mult, offset, q, o_rot, o_pos)
    for r in range(len(need)):
        tip_pose(tip_joint, tip_rotation, tip_position, o_rot, o_pos, need[r], rot[r], pos[r])
    cost, worst = 0.0, 0.0
    for a in range(n_active):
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
    if has_posture:
        c_r = 0.0
        for i in range(len(qc)):
            e = pw[i] * (posture[i] - qc[i])
            e_r[i] = e
            c_r += e * e
        cost += c_r
        within = within and c_r < tolerance2
    return cost, within


@njit(**JIT)
def _damped_step(aw_all, grad_all, ata_all, jo0, e_o, ew, e_r, pw, pw2, has_posture, orient, frozen, any_frozen,
                 fixed, lam, orientation_weight, reg, secondary_max_step):  # fmt: skip
    """One damped least-squares step (n,) of the joints not `frozen`, the frozen ones taking `fixed`; plus, if
    `orient`, the orientation step in the damped null space of the position (and posture) tasks."""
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
        if has_posture:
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
    sol = _cholesky_solve(h, rhs)
    dq = np.empty(n)
    for j in range(n):
        dq[j] = sol[j, 0] + fixed[j]
    if orient:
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
        z = _cholesky_solve(jon.T @ jon + reg, (jon.T @ resid).reshape(n, 1))
        d2 = orientation_weight * (null @ z)[:, 0]
        peak = np.abs(d2).max()
        if peak > secondary_max_step:
            d2 *= secondary_max_step / peak
        dq += d2
    return dq


@njit(**JIT)
def solve(tree_a, tree_b, group_cols, group_start, lower, upper, r_t, origin, thumb, constants, q0, active, base,
          coupling, rotation, damping, tolerance, max_iterations, orientation_weight, frame_step, posture,
          posture_weight, has_posture, task_weight):  # fmt: skip
    """One frame's IK; returns (q (nq,), target (F, 3), position_error (F,), orientation_error (F,), iterations,
    converged). Arguments as `FingertipIK.solve`'s, in the hand frame; `task_weight` (F,) (ones for none)."""
    stall, max_step, thumb_weight, max_growth = constants[0], constants[1], constants[2], constants[3]
    limit_eps = constants[4]
    secondary_iterations, secondary_max_step, secondary_damping = constants[5], constants[6], constants[7]
    secondary_tolerance, active_set_passes = constants[8], constants[9]
    parent, axis, source, mult = tree_a[0], tree_a[3], tree_a[4], tree_a[5]
    tip_joint = tree_b[0]
    n_f = len(active)
    nq = len(q0)
    # --- the frame: active set, box, weights, targets in the root link's frame ------------------------------
    n_a = 0
    for f in range(n_f):
        if active[f]:
            n_a += 1
    rows = np.empty(n_a, dtype=np.int64)
    n = 0
    a = 0
    for f in range(n_f):
        if active[f]:
            rows[a] = f
            a += 1
            n += group_start[f + 1] - group_start[f]
    cols = np.empty(n, dtype=np.int64)
    joint_rows = np.empty(n, dtype=np.int64)
    i = 0
    thumb_row = -1
    for a in range(n_a):
        f = rows[a]
        if f == thumb:
            thumb_row = a
        for g in range(group_start[f], group_start[f + 1]):
            cols[i] = group_cols[g]
            joint_rows[i] = f
            i += 1
    n_need = n_a if thumb_row >= 0 else n_a + 1
    need = np.empty(n_need, dtype=np.int64)
    need[:n_a] = rows
    thumb_need = thumb_row
    if thumb_row < 0:
        need[n_a] = thumb
        thumb_need = n_a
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
    if thumb_row >= 0:
        weight[thumb_row] = 1.0 - (1.0 - thumb_weight) * c_max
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
    if has_posture:
        for i in range(n):
            pw[i] = posture_weight[joint_rows[i]]
            if pw[i] != 0.0:
                use_posture = True
        if use_posture:
            for i in range(n):
                rest[i] = posture[cols[i]]
                pw2[i] = pw[i] * pw[i]
    base_root = np.empty((n_a, 3))  # e_root = base_root + c p_thumb − p_f
    rot_target = np.empty((n_a, 3, 3))  # r_tᵀ rotation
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
    tolerance2 = tolerance * tolerance
    use_orientation = orientation_weight > 0.0
    reg = secondary_damping * np.eye(n)

    # --- buffers: the current point and the best ----------------------------------------------------------
    n_joints = len(parent)
    o_rot = np.empty((n_joints, 3, 3))
    o_pos = np.empty((n_joints, 3))
    pos, rot = np.empty((n_need, 3)), np.empty((n_need, 3, 3))
    e_p, ew, e_r = np.empty((n_a, 3)), np.empty(3 * n_a), np.zeros(n)
    b_q, b_qc = q0.copy(), qc0.copy()
    b_pos, b_rot = np.empty((n_need, 3)), np.empty((n_need, 3, 3))
    b_e_p, b_ew, b_e_r = np.empty((n_a, 3)), np.empty(3 * n_a), np.zeros(n)
    b_cost, b_within = np.inf, False
    jac = np.empty((6, nq))
    aw = np.empty((3 * n_a, n))
    jo = np.empty((3 * n_a, n))
    e_o = np.empty(3 * n_a)
    grad = np.empty(n)
    ata = np.empty((n, n))
    frozen = np.zeros(n, dtype=np.bool_)
    fixed = np.zeros(n)
    tmp_pos = np.empty(3)

    best_cost, mu = np.inf, 1.0
    iterations = secondary = 0
    q, qc = q0.copy(), qc0.copy()
    have_lin = False
    while True:
        cost, within = _evaluate(
            tree_a, tree_b, q, qc, need, n_a, thumb_need, base_root, c, row_weight, row_scale, rest, pw,
            use_posture, tolerance2, o_rot, o_pos, pos, rot, e_p, ew, e_r,
        )  # fmt: skip
        if cost < best_cost or within:  # accepted (within tolerance, orientation may cost position)
            stalled = cost > stall * best_cost
            b_q[:], b_qc[:], b_pos[:], b_rot[:] = q, qc, pos, rot
            b_e_p[:], b_ew[:], b_e_r[:] = e_p, ew, e_r
            b_cost, b_within = cost, within
            best_cost = cost
            have_lin = False  # the best point's linearization, computed once it steps from there
            mu = max(mu / 3.0, 1.0)
            if (secondary >= secondary_iterations) if within else stalled:
                break
        else:  # rejected: back to the best point, more damping (Levenberg–Marquardt)
            mu *= 8.0
            if mu > max_growth:
                break
        if iterations >= max_iterations:
            break
        orient = use_orientation and mu <= 1.0  # after a rejected step, a pure position step
        if not have_lin:  # o_rot/o_pos hold the forward kinematics of the best point: the last evaluation's
            have_lin = True
            for a in range(n_a):
                f = need[a]
                tip_jacobian(parent, axis, source, mult, tip_joint, o_rot, o_pos, f, b_pos[a], jac)
                for d in range(3):
                    for i in range(n):
                        aw[3 * a + d, i] = weight[a] * jac[d, cols[i]]
                        jo[3 * a + d, i] = jac[3 + d, cols[i]]
            if followers:
                tip_jacobian(parent, axis, source, mult, tip_joint, o_rot, o_pos, thumb, b_pos[thumb_need], jac)
                for a in range(n_a):
                    cw = weight[a] * c[a]
                    for d in range(3):
                        for i in range(n):
                            aw[3 * a + d, i] -= cw * jac[d, cols[i]]
            if orient:  # sin(θ)·axis of each tip's rotation error, target · reachedᵀ
                for a in range(n_a):
                    m = rot_target[a] @ b_rot[a].T
                    e_o[3 * a] = 0.5 * (m[2, 1] - m[1, 2])
                    e_o[3 * a + 1] = 0.5 * (m[0, 2] - m[2, 0])
                    e_o[3 * a + 2] = 0.5 * (m[1, 0] - m[0, 1])
            grad[:] = 0.0
            ata[:] = 0.0
            _gram(aw, b_ew, grad, ata)
            if use_posture:
                for j in range(n):
                    grad[j] += pw[j] * b_e_r[j]
                    ata[j, j] += pw2[j]
        lam = mu * (0.5 * b_cost + damping) + 1e-12  # Sugihara: E + w̄, raised after a rejected step
        # Box step by active set: joints at the box pushed outwards held from the start; a joint a step would
        # take out of the box stops there and the rest is solved again.
        any_frozen = False
        for i in range(n):
            frozen[i] = (b_qc[i] <= box_lo[i] + limit_eps and grad[i] < 0.0) or (
                b_qc[i] >= box_hi[i] - limit_eps and grad[i] > 0.0
            )
            any_frozen = any_frozen or frozen[i]
            fixed[i] = 0.0
        dq = fixed
        for _ in range(active_set_passes):
            dq = _damped_step(
                aw, grad, ata, jo, e_o, b_ew, b_e_r, pw, pw2, use_posture, orient, frozen, any_frozen, fixed, lam,
                orientation_weight, reg, secondary_max_step,
            )  # fmt: skip
            outward = False
            for i in range(n):
                reach = b_qc[i] + dq[i]
                if reach < box_lo[i] or reach > box_hi[i]:
                    outward = True
                    frozen[i] = True
                    fixed[i] = min(max(reach, box_lo[i]), box_hi[i]) - b_qc[i]
            if not outward:
                break
            any_frozen = True
        peak = np.abs(dq).max()
        if b_within:  # every task holds: at most secondary_iterations more for the orientation, while it moves
            if not use_orientation or peak < secondary_tolerance:
                break
            secondary += 1
        if peak > max_step:
            dq *= max_step / peak
        iterations += 1
        q[:] = b_q
        for i in range(n):
            qc[i] = min(max(b_qc[i] + dq[i], box_lo[i]), box_hi[i])
            q[cols[i]] = qc[i]

    # --- the best point's residuals and the position targets it met, hand frame ---------------------------
    pos_err, rot_err = np.zeros(n_f), np.zeros(n_f)
    for a in range(n_a):
        f = rows[a]
        pos_err[f] = math.sqrt(b_e_p[a, 0] ** 2 + b_e_p[a, 1] ** 2 + b_e_p[a, 2] ** 2)
        cos = ((rot_target[a] * b_rot[a]).sum() - 1.0) / 2.0
        rot_err[f] = math.acos(min(max(cos, -1.0), 1.0))
    for d in range(3):  # the thumb tip in the hand frame: (p − origin) r_tᵀ
        tmp_pos[d] = 0.0
    for d in range(3):
        for e in range(3):
            tmp_pos[d] += (b_pos[thumb_need, e] - origin[e]) * r_t[d, e]
    target = np.empty((n_f, 3))
    for f in range(n_f):
        for d in range(3):
            target[f, d] = base[f, d] + coupling[f] * tmp_pos[d]
    return b_q, target, pos_err, rot_err, iterations, b_within
