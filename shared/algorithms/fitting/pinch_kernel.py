"""The pinch stage's damped least-squares IK in one compiled call, on the PH's own `KinematicTree` (the tree the
mapper's `TipKinematics` holds): the same forward kinematics and tip Jacobians (`tree_kernel`) and the same SPD
solve (`spd_kernel`) as the mapper's IK, no kinematics of its own. `pinch` documents what the stage does.

Tips are compared in the hand frame (the stage's tolerance is per coordinate there); the tree computes in its root
link's frame, so tip positions and Jacobian rows are turned by the root → hand rotation. The joint step itself
does not depend on the frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shared.models.hands.spd_kernel import cholesky_solve
from shared.models.hands.tree_kernel import JIT, forward, tip_jacobian, tip_pose


@njit(**JIT)
def _hand_tips(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, r_t,
               origin, q, o_rot, o_pos, tip_rot, tip_root, tips):  # fmt: skip
    """Forward kinematics at q, then every fingertip's origin: tip_root (F, 3) [m] in the root link's frame (what
    `tip_jacobian` takes), tips (F, 3) [m] in the hand frame."""
    forward(parent, rotation, position, axis, source, mult, offset, q, o_rot, o_pos)
    for f in range(len(tip_joint)):
        tip_pose(tip_joint, tip_rotation, tip_position, o_rot, o_pos, f, tip_rot, tip_root[f])
        p0, p1, p2 = tip_root[f, 0] - origin[0], tip_root[f, 1] - origin[1], tip_root[f, 2] - origin[2]
        for r in range(3):
            tips[f, r] = r_t[r, 0] * p0 + r_t[r, 1] * p1 + r_t[r, 2] * p2


@njit(**JIT)
def _hand_jacobian(parent, axis, source, mult, tip_joint, r_t, o_rot, o_pos, f, tip_root, jac, out):
    """Fingertip f's position Jacobian (3, nq) [m/rad], rows in the hand frame (`jac` (6, nq) a work buffer)."""
    tip_jacobian(parent, axis, source, mult, tip_joint, o_rot, o_pos, f, tip_root[f], jac)
    for k in range(jac.shape[1]):
        j0, j1, j2 = jac[0, k], jac[1, k], jac[2, k]
        for r in range(3):
            out[r, k] = r_t[r, 0] * j0 + r_t[r, 1] * j1 + r_t[r, 2] * j2


@njit(**JIT)
def pinch_solve(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position,
                r_t, origin, q, human, contact, far, poses, lower, upper, iterations, tolerance, damping, max_step,
                settle, distance, natural, active):  # fmt: skip
    """The stage on the fitted PH joints q (nq,) [rad], in place, given the person's thumb–finger distances
    human (4,) [m]. The tree is the PH's: digit c (thumb, index, …, little) is tip c and joints 4c..4c+3.
    contact (4,) [m], far [m] and poses (4, nq) [rad] (the contact poses) as `PinchStage`'s; lower, upper (nq,)
    [rad]. Writes the PH distances after the stage and at the fitted angles, distance and natural (4,) [m], and
    active (4,) (bool: the fingers moved); returns the steps taken."""
    nq, n_tips = len(q), len(tip_joint)
    o_rot, o_pos = np.empty((len(parent), 3, 3)), np.empty((len(parent), 3))
    tip_rot, tip_root, tips = np.empty((3, 3)), np.empty((n_tips, 3)), np.empty((n_tips, 3))
    _hand_tips(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, r_t,
               origin, q, o_rot, o_pos, tip_rot, tip_root, tips)  # fmt: skip
    n = 0
    for i in range(4):
        v0, v1, v2 = tips[i + 1, 0] - tips[0, 0], tips[i + 1, 1] - tips[0, 1], tips[i + 1, 2] - tips[0, 2]
        natural[i] = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        distance[i] = natural[i]
        active[i] = human[i] < far
        if active[i]:
            n += 1
    if n == 0:
        return 0
    fingers = np.empty(n, dtype=np.int64)  # tip indices of the moved fingers
    goal = np.empty((n, 3))  # [m] wanted finger tip − thumb tip, hand frame
    weight = np.empty(4)
    a = 0
    for i in range(4):
        weight[i] = min(max((human[i] - contact[i]) / (far - contact[i]), 0.0), 1.0)
        if active[i]:
            fingers[a] = i + 1
            for r in range(3):
                goal[a, r] = weight[i] * (tips[i + 1, r] - tips[0, r])
            a += 1
    # Start each moved finger towards its contact pose, the thumb towards the nearest finger's (first on a tie).
    closest = 0
    for i in range(1, 4):
        if weight[i] < weight[closest]:
            closest = i
    cols = np.empty(4 * (n + 1), dtype=np.int64)  # the moved joints: the thumb's, then each finger's
    for k in range(4):
        cols[k] = k
    for a in range(n):
        f = fingers[a]
        pull = 1.0 - weight[f - 1]
        for k in range(4):
            c = 4 * f + k
            cols[4 * (a + 1) + k] = c
            q[c] += pull * (poses[f - 1, c] - q[c])
    pull = 1.0 - weight[closest]
    for k in range(4):
        c = cols[k]
        q[c] += pull * (poses[closest, c] - q[c])

    jac, j_thumb, j_finger = np.empty((6, nq)), np.empty((3, nq)), np.empty((3, nq))
    e = np.empty((3 * n, nq))  # rows of finger block a: J_finger − J_thumb (the digits share no joint)
    err, h, step = np.empty((3 * n, 1)), np.empty((3 * n, 3 * n)), np.empty(nq)
    steps, settled = 0, False
    while True:
        _hand_tips(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position,
                   r_t, origin, q, o_rot, o_pos, tip_rot, tip_root, tips)  # fmt: skip
        worst = 0.0
        for a in range(n):
            f = fingers[a]
            for r in range(3):
                x = tips[f, r] - tips[0, r] - goal[a, r]
                err[3 * a + r, 0] = -x
                worst = max(worst, abs(x))
        if steps == iterations or settled or worst < tolerance:
            break
        # (E Eᵀ + λI) y = −err, step = Eᵀ y: the damped least-squares step in its dual form (3n unknowns).
        _hand_jacobian(parent, axis, source, mult, tip_joint, r_t, o_rot, o_pos, 0, tip_root, jac, j_thumb)
        for a in range(n):
            _hand_jacobian(parent, axis, source, mult, tip_joint, r_t, o_rot, o_pos, fingers[a], tip_root, jac,
                           j_finger)  # fmt: skip
            for r in range(3):
                for k in range(nq):
                    e[3 * a + r, k] = j_finger[r, k] - j_thumb[r, k]
        for r in range(3 * n):
            for s in range(r + 1):
                acc = 0.0
                for c in cols:
                    acc += e[r, c] * e[s, c]
                h[r, s] = acc
                h[s, r] = acc
            h[r, r] += damping
        y = cholesky_solve(h, err)
        biggest = 0.0
        for c in cols:
            acc = 0.0
            for r in range(3 * n):
                acc += e[r, c] * y[r, 0]
            step[c] = acc
            biggest = max(biggest, abs(acc))
        scale = max_step / biggest if biggest > max_step else 1.0  # a trust region: far tips would overshoot
        moved = 0.0  # the largest joint motion of this step, after the limits
        for c in cols:
            old = q[c]
            new = min(max(old + step[c] * scale, lower[c]), upper[c])
            q[c] = new
            moved = max(moved, abs(new - old))
        settled = moved < settle
        steps += 1
    for i in range(4):
        v0, v1, v2 = tips[i + 1, 0] - tips[0, 0], tips[i + 1, 1] - tips[0, 1], tips[i + 1, 2] - tips[0, 2]
        distance[i] = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    return steps
