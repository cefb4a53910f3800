"""The fit of one frame in one compiled call (Numba, no fast-math, as `tree_kernel`): per digit the closed-form
start from bone directions, the Gauss–Newton steps within the limits, the score and the PH's tip, on the digit
chains' trees (`digit_tree`) through the mapper's kinematics kernels (`tree_kernel`) and SPD solve (`spd_kernel`).

One call a frame rather than one a digit: entering compiled code costs a few µs a call, about what a digit's
whole fit costs inside it. `fit` documents the warm start and the restarts this carries out.

The trees are the fitter's ten chains: 0…4 the person's digits with their bases at the origin (each digit is
fitted relative to its keypoint base), 5…9 the PH's own digits, for its tips at the fitted angles. Tree arrays are
the stacked `KinematicTree`'s in field order (`*trees.joints, *trees.tips`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shared.models.hands.spd_kernel import cholesky_solve
from shared.models.hands.tree_kernel import JIT, forward, tip_jacobian, tip_pose

AXIS_WEIGHT = 1 / 0.03  # [1/m] weight of the flexion axis against the first bone in a digit's azimuth
UNDEFINED2 = 0.005**2  # [m²] below this the azimuth is undefined: the previous frame's is kept
AZIMUTH_DEFINED2 = 1e-12  # [m⁴] below this Σ ρ_k T_k has no direction: the finger's azimuth stays
DIGIT_BASES = (1, 5, 9, 13, 17)  # mediapipe21 index of each digit's base; its three points follow it
N_DIGITS = 5


@njit(**JIT)
def start_angles(base, p1, p2, p3, thumb, previous_azimuth, out):
    """out = [a, t1, t2, t3] [rad] of one digit from its bone directions (palm frame points (3,) [m]); limits not
    applied.

    Azimuth from the first bone seen from above plus the flexion axis turned into the digit's direction (for a
    curled finger whose later bones point back; the thumb uses its first two bones only); each flexion is the
    angle from the previous bone in the digit plane; the thumb's IP is its distal bone's sideways angle.
    """
    b0x, b0y, b0z = p1[0] - base[0], p1[1] - base[1], p1[2] - base[2]
    b1x, b1y, b1z = p2[0] - p1[0], p2[1] - p1[1], p2[2] - p1[2]
    b2x, b2y, b2z = p3[0] - p2[0], p3[1] - p2[1], p3[2] - p2[2]
    if thumb:
        sx, sy = 2 * b0x + b1x, 2 * b0y + b1y
    else:
        nx = b0y * b1z - b0z * b1y + b1y * b2z - b1z * b2y
        ny = b0z * b1x - b0x * b1z + b1z * b2x - b1x * b2z
        sx, sy = b0x - ny * AXIS_WEIGHT, b0y + nx * AXIS_WEIGHT
    a = math.atan2(sx, sy) if sx * sx + sy * sy >= UNDEFINED2 else previous_azimuth
    sa, ca = math.sin(a), math.cos(a)
    al0, al1, al2 = b0x * sa + b0y * ca, b1x * sa + b1y * ca, b2x * sa + b2y * ca
    out[0] = a
    out[1] = math.atan2(b0z, al0)
    out[2] = math.atan2(al0 * b1z - b0z * al1, al0 * al1 + b0z * b1z)
    if thumb:
        n1 = math.hypot(al1, b1z)
        if n1 == 0.0:
            n1 = 1.0
        out[3] = math.atan2(b2x * ca - b2y * sa, (al1 * al2 + b1z * b2z) / n1)
    else:
        out[3] = math.atan2(al1 * b2z - b1z * al2, al1 * al2 + b1z * b2z)


@njit(**JIT)
def clamp_start(q, lo, hi, thumb):
    """`start_angles` within the limits, base to tip, in place: a flexion's clamped excess goes to the next."""
    q[0] = min(max(q[0], lo[0]), hi[0])
    t1 = min(max(q[1], lo[1]), hi[1])
    carry = q[1] - t1
    t2 = min(max(q[2] + carry, lo[2]), hi[2])
    carry = 0.0 if thumb else carry + q[2] - t2
    q[3] = min(max(q[3] + carry, lo[3]), hi[3])
    q[1], q[2] = t1, t2


@njit(**JIT)
def _points(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, i, q,
            o_rot, o_pos, tip_rot, points):  # fmt: skip
    """Chain i's joint frames and its three points, points (3, 3) [m], at its joints q (4,) [rad]."""
    forward(parent[i], rotation[i], position[i], axis[i], source[i], mult[i], offset[i], q, o_rot, o_pos)
    for k in range(3):
        tip_pose(tip_joint[i], tip_rotation[i], tip_position[i], o_rot, o_pos, k, tip_rot, points[k])


@njit(**JIT)
def _score(points, targets, distances):
    """Sum of squared distances [m²] of the three points (3, 3) to the targets (3, 3); distances (3,) [m]."""
    cost = 0.0
    for k in range(3):
        e0, e1, e2 = points[k, 0] - targets[k, 0], points[k, 1] - targets[k, 1], points[k, 2] - targets[k, 2]
        e = e0 * e0 + e1 * e1 + e2 * e2
        distances[k] = math.sqrt(e)
        cost += e
    return cost


@njit(**JIT)
def limited_step(q, step, m, g, lo, hi, first):
    """q − step within [lo, hi] in place, over the joints first…, `step` = m⁻¹g (m SPD): the whole step where it
    stays inside; else joints the step pushes past a limit are held there and the others re-solved once (one
    active-set pass: the held joints' neighbours take up what they cannot do)."""
    n = len(q)
    inside = True
    for k in range(first, n):
        new = q[k] - step[k]
        inside = inside and lo[k] <= new <= hi[k]
    if inside:  # most steps: no copies, no re-solve
        for k in range(first, n):
            q[k] -= step[k]
        return
    free = np.empty(n, dtype=np.int64)
    n_free = 0
    rhs = g.copy()
    for k in range(first, n):
        new = q[k] - step[k]
        if lo[k] <= new <= hi[k]:
            free[n_free] = k
            n_free += 1
        else:
            step[k] = q[k] - (lo[k] if new < lo[k] else hi[k])  # the step that reaches the limit
            for r in range(n):
                rhs[r] -= m[r, k] * step[k]
    if n_free < n - first:
        sub, b = np.empty((n_free, n_free)), np.empty((n_free, 1))
        for r in range(n_free):
            b[r, 0] = rhs[free[r]]
            for s in range(n_free):
                sub[r, s] = m[free[r], free[s]]
        x = cholesky_solve(sub, b)
        for r in range(n_free):
            step[free[r]] = x[r, 0]
    for k in range(first, n):
        q[k] = min(max(q[k] - step[k], lo[k]), hi[k])


@njit(**JIT)
def _fit_finger(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, i,
                q, targets, lo, hi, iterations, damping, o_rot, o_pos, tip_rot, jac, points):  # fmt: skip
    """A finger (chain i) fitted from its joints q (4,) [rad], in place, to its PIP, DIP, tip targets (3, 3)
    [m, relative to its base]; leaves its points at the result in `points` (3, 3).

    Each iteration sets the azimuth to its exact optimum for the current flexions (the points' along-distances ρ
    weight the targets: a = atan2 of Σ ρ_k T_k seen from above), then takes one Gauss–Newton step of the three
    flexions in the finger's plane (a 3×3 system: the azimuth and the flexions do not couple for a planar
    finger), within the limits; the azimuth is set once more at the end.
    """
    m, g, step = np.empty((4, 4)), np.empty((4, 1)), np.empty(4)
    it = 0
    while True:
        _points(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, i, q,
                o_rot, o_pos, tip_rot, points)  # fmt: skip
        # The plane's along axis u = (sin a, cos a, 0) at the evaluated azimuth: ρ_k = point_k · u.
        su, cu = math.sin(q[0]), math.cos(q[0])
        sx, sy = 0.0, 0.0
        for k in range(3):
            rho = points[k, 0] * su + points[k, 1] * cu
            sx += rho * targets[k, 0]
            sy += rho * targets[k, 1]
        if sx * sx + sy * sy > AZIMUTH_DEFINED2:
            q[0] = min(max(math.atan2(sx, sy), lo[0]), hi[0])
        if it == iterations:
            break
        it += 1
        sa, ca = math.sin(q[0]), math.cos(q[0])
        # Residuals (along the new azimuth's u, height) and the flexions' columns in the plane (∂ along, ∂ height:
        # a flexion moves a point within the plane, whatever the azimuth).
        m[:] = 0.0
        g[:] = 0.0
        for k in range(3):
            e_u = points[k, 0] * su + points[k, 1] * cu - (targets[k, 0] * sa + targets[k, 1] * ca)
            e_z = points[k, 2] - targets[k, 2]
            tip_jacobian(parent[i], axis[i], source[i], mult[i], tip_joint[i], o_rot, o_pos, k, points[k], jac)
            for r in range(1, 4):
                u_r, z_r = jac[0, r] * su + jac[1, r] * cu, jac[2, r]
                g[r, 0] += u_r * e_u + z_r * e_z
                for s in range(1, r + 1):
                    m[r, s] += u_r * (jac[0, s] * su + jac[1, s] * cu) + z_r * jac[2, s]
        for r in range(1, 4):
            m[r, r] += damping
            for s in range(1, r):
                m[s, r] = m[r, s]
        x = cholesky_solve(m[1:, 1:], g[1:])
        step[0] = 0.0
        for r in range(1, 4):
            step[r] = x[r - 1, 0]
        limited_step(q, step, m, g[:, 0], lo, hi, 1)
    _points(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, i, q,
            o_rot, o_pos, tip_rot, points)  # fmt: skip


@njit(**JIT)
def _fit_thumb(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, i,
               q, targets, lo, hi, iterations, damping, o_rot, o_pos, tip_rot, jac, points):  # fmt: skip
    """The thumb (chain i) fitted as `_fit_finger` to its MCP, IP, tip targets: Gauss–Newton steps over all four
    joints (its IP turns the tip out of the flexion plane, which couples the azimuth), within the limits."""
    m, g, step = np.empty((4, 4)), np.empty((4, 1)), np.empty(4)
    for _ in range(iterations):
        _points(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, i, q,
                o_rot, o_pos, tip_rot, points)  # fmt: skip
        m[:] = 0.0
        g[:] = 0.0
        for k in range(3):
            tip_jacobian(parent[i], axis[i], source[i], mult[i], tip_joint[i], o_rot, o_pos, k, points[k], jac)
            for d in range(3):
                e = points[k, d] - targets[k, d]
                for r in range(4):
                    g[r, 0] += jac[d, r] * e
                    for s in range(r + 1):
                        m[r, s] += jac[d, r] * jac[d, s]
        for r in range(4):
            m[r, r] += damping
            for s in range(r):
                m[s, r] = m[r, s]
        x = cholesky_solve(m, g)
        for r in range(4):
            step[r] = x[r, 0]
        limited_step(q, step, m, g[:, 0], lo, hi, 0)
    _points(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, i, q,
            o_rot, o_pos, tip_rot, points)  # fmt: skip


@njit(**JIT)
def _fit_digit(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, c,
               q, targets, lo, hi, iterations, damping, o_rot, o_pos, tip_rot, jac, points):  # fmt: skip
    """Digit c's fit (`_fit_thumb` for the thumb, else `_fit_finger`) on the person's chain c."""
    if c == 0:
        _fit_thumb(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, c,
                   q, targets, lo, hi, iterations, damping, o_rot, o_pos, tip_rot, jac, points)  # fmt: skip
    else:
        _fit_finger(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, c,
                    q, targets, lo, hi, iterations, damping, o_rot, o_pos, tip_rot, jac, points)  # fmt: skip


@njit(**JIT)
def fit_frame(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, palm,
              lower, upper, previous, moved, held, warm, iterations, damping, retry2, jump2, q, fitted, residual,
              ph_tips):  # fmt: skip
    """One frame's fit of the person's five digits to the palm-frame keypoints palm (21, 3) [m].

    lower, upper (20,) [rad] the PH limits; previous (20,) [rad] and moved (21, 3) [m] the previous frame's
    angles and keypoints; held (5,) [m²] per digit the warm cost at which its last residual restart lost (0:
    none), updated in place; warm: start from `previous`; iterations Gauss–Newton steps, damping [m²]; retry2 [m²]
    the warm cost above which a digit restarts from the closed form, jump2 [m²] the squared keypoint motion that
    makes it start there. Writes q (20,) [rad], fitted (21, 3) [m] the model's points (palm frame), residual (21,)
    [m] their distances to the keypoints (0 at the wrist and the bases), ph_tips (5, 3) [m] the PH's tips at q.
    """
    o_rot, o_pos, tip_rot, jac = np.empty((5, 3, 3)), np.empty((5, 3)), np.empty((3, 3)), np.empty((6, 4))
    targets, points, other, distances = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
    q_warm, q_cold = np.empty(4), np.empty(4)
    fitted[0] = 0.0
    residual[0] = 0.0
    for c in range(N_DIGITS):
        ib = DIGIT_BASES[c]
        lo, hi = lower[4 * c : 4 * c + 4], upper[4 * c : 4 * c + 4]
        for k in range(3):
            for d in range(3):
                targets[k, d] = palm[ib + 1 + k, d] - palm[ib, d]
        cost = 0.0
        cold = not warm
        jumped = False
        if warm:  # from the previous frame's solution, unless the digit's points jumped since
            for k in range(ib + 1, ib + 4):
                e0, e1, e2 = palm[k, 0] - moved[k, 0], palm[k, 1] - moved[k, 1], palm[k, 2] - moved[k, 2]
                if e0 * e0 + e1 * e1 + e2 * e2 > jump2:
                    jumped = True
                    break
            q_warm[:] = previous[4 * c : 4 * c + 4]
            _fit_digit(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position,
                       c, q_warm, targets, lo, hi, iterations, damping, o_rot, o_pos, tip_rot, jac, points)  # fmt: skip
            cost = _score(points, targets, distances)
            cold = jumped or (cost > retry2 and cost > held[c])
        if cold:  # from the closed-form start (first frame, or the warm start ended far from the points)
            start_angles(palm[ib], palm[ib + 1], palm[ib + 2], palm[ib + 3], c == 0, previous[4 * c], q_cold)
            clamp_start(q_cold, lo, hi, c == 0)
            if iterations:
                _fit_digit(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation,
                           tip_position, c, q_cold, targets, lo, hi, iterations, damping, o_rot, o_pos, tip_rot, jac,
                           other)  # fmt: skip
            else:
                _points(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation,
                        tip_position, c, q_cold, o_rot, o_pos, tip_rot, other)  # fmt: skip
            cold_cost = _score(other, targets, distances)
            if warm and not jumped:  # a residual restart: hold off the next while the warm result is no worse
                held[c] = 0.0 if cold_cost < cost else cost
            if not warm or cold_cost < cost:
                q_warm[:] = q_cold
                points[:] = other
                cost = cold_cost
        q[4 * c : 4 * c + 4] = q_warm
        fitted[ib] = palm[ib]
        residual[ib] = 0.0
        for k in range(3):
            for d in range(3):
                fitted[ib + 1 + k, d] = palm[ib, d] + points[k, d]
        _score(points, targets, distances)
        residual[ib + 1 : ib + 4] = distances
        _points(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position,
                N_DIGITS + c, q_warm, o_rot, o_pos, tip_rot, other)  # fmt: skip
        ph_tips[c] = other[2]
