"""Forward kinematics and fingertip Jacobians of a `KinematicTree`, compiled (Numba, no fast-math: the same
IEEE operations in every process, so a replay computes what the live run computed).

The 3×3 products are written out: at this size a call into BLAS costs more than the arithmetic. Arguments are the
tree's arrays in field order, `*tree.joints` (`Joints`) and `*tree.tips` (`TipFrames`): flat arrays rather than the
named tuples themselves, because Numba's dispatcher types a plain array argument in C and a named tuple in Python
(a few µs a call). Results go into caller-owned buffers, the kernels allocate nothing.
"""

from __future__ import annotations

import math
from typing import Literal, TypedDict

import numpy as np
from numba import njit


class JitOptions(TypedDict):
    """`njit`'s keyword arguments that every kernel shares (typed, so that `njit(**JIT)` is checked)."""

    cache: bool
    error_model: Literal["python", "numpy"]
    nogil: bool


JIT: JitOptions = {"cache": True, "error_model": "numpy", "nogil": True}


@njit(**JIT)
def forward(parent, rotation, position, axis, source, mult, offset, q, o_rot, o_pos):
    """Every joint's frame at q (nq,) [rad]: o_rot (J, 3, 3), o_pos (J, 3) [m], root link's frame."""
    o_rot[0] = np.eye(3)
    o_pos[0] = 0.0
    for j in range(1, len(parent)):
        p = parent[j]
        theta = mult[j] * q[source[j]] + offset[j]
        c, s = math.cos(theta), math.sin(theta)
        x, y, z = axis[j, 0], axis[j, 1], axis[j, 2]
        t = 1.0 - c
        # Rodrigues: the joint's own rotation, then the placement before it, then the parent's frame.
        a00, a01, a02 = c + t * x * x, t * x * y - s * z, t * x * z + s * y
        a10, a11, a12 = t * x * y + s * z, c + t * y * y, t * y * z - s * x
        a20, a21, a22 = t * x * z - s * y, t * y * z + s * x, c + t * z * z
        for r in range(3):
            b0 = (
                o_rot[p, r, 0] * rotation[j, 0, 0]
                + o_rot[p, r, 1] * rotation[j, 1, 0]
                + o_rot[p, r, 2] * rotation[j, 2, 0]
            )
            b1 = (
                o_rot[p, r, 0] * rotation[j, 0, 1]
                + o_rot[p, r, 1] * rotation[j, 1, 1]
                + o_rot[p, r, 2] * rotation[j, 2, 1]
            )
            b2 = (
                o_rot[p, r, 0] * rotation[j, 0, 2]
                + o_rot[p, r, 1] * rotation[j, 1, 2]
                + o_rot[p, r, 2] * rotation[j, 2, 2]
            )
            o_pos[j, r] = o_pos[p, r] + (
                o_rot[p, r, 0] * position[j, 0] + o_rot[p, r, 1] * position[j, 1] + o_rot[p, r, 2] * position[j, 2]
            )
            o_rot[j, r, 0] = b0 * a00 + b1 * a10 + b2 * a20
            o_rot[j, r, 1] = b0 * a01 + b1 * a11 + b2 * a21
            o_rot[j, r, 2] = b0 * a02 + b1 * a12 + b2 * a22


@njit(**JIT)
def tip_pose(tip_joint, tip_rotation, tip_position, o_rot, o_pos, f, out_rot, out_pos):
    """Fingertip f's frame from the joint frames of `forward`: out_rot (3, 3), out_pos (3,) [m]."""
    j = tip_joint[f]
    for r in range(3):
        out_pos[r] = o_pos[j, r] + (
            o_rot[j, r, 0] * tip_position[f, 0]
            + o_rot[j, r, 1] * tip_position[f, 1]
            + o_rot[j, r, 2] * tip_position[f, 2]
        )
        for col in range(3):
            out_rot[r, col] = (
                o_rot[j, r, 0] * tip_rotation[f, 0, col]
                + o_rot[j, r, 1] * tip_rotation[f, 1, col]
                + o_rot[j, r, 2] * tip_rotation[f, 2, col]
            )


@njit(**JIT)
def tip_jacobian(parent, axis, source, mult, tip_joint, o_rot, o_pos, f, tip_pos, out):
    """Fingertip f's Jacobian (6, nq) [m/rad; rad/rad] at its origin `tip_pos` (3,), axes of the root link's
    frame (Pinocchio's LOCAL_WORLD_ALIGNED), columns the actuated joints (a coupled joint adds mult × its column
    to its driver's). Zeroes `out` first."""
    out[:] = 0.0
    j = tip_joint[f]
    while j > 0:
        k, m = source[j], mult[j]
        w0 = o_rot[j, 0, 0] * axis[j, 0] + o_rot[j, 0, 1] * axis[j, 1] + o_rot[j, 0, 2] * axis[j, 2]
        w1 = o_rot[j, 1, 0] * axis[j, 0] + o_rot[j, 1, 1] * axis[j, 1] + o_rot[j, 1, 2] * axis[j, 2]
        w2 = o_rot[j, 2, 0] * axis[j, 0] + o_rot[j, 2, 1] * axis[j, 1] + o_rot[j, 2, 2] * axis[j, 2]
        r0, r1, r2 = tip_pos[0] - o_pos[j, 0], tip_pos[1] - o_pos[j, 1], tip_pos[2] - o_pos[j, 2]
        out[0, k] += m * (w1 * r2 - w2 * r1)
        out[1, k] += m * (w2 * r0 - w0 * r2)
        out[2, k] += m * (w0 * r1 - w1 * r0)
        out[3, k] += m * w0
        out[4, k] += m * w1
        out[5, k] += m * w2
        j = parent[j]


@njit(**JIT)
def tip_poses(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, q,
              o_rot, o_pos, out_rot, out_pos):  # fmt: skip
    """Every fingertip's frame at q: out_rot (F, 3, 3), out_pos (F, 3) [m], root link's frame."""
    forward(parent, rotation, position, axis, source, mult, offset, q, o_rot, o_pos)
    for f in range(len(tip_joint)):
        tip_pose(tip_joint, tip_rotation, tip_position, o_rot, o_pos, f, out_rot[f], out_pos[f])


@njit(**JIT)
def hand_tip_poses(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position,
                   r_t, origin, q, o_rot, o_pos, out_rot, out_pos):  # fmt: skip
    """Every fingertip's frame at q in the hand frame (r_t the root→hand rotation, origin the hand frame's origin
    in the root link's frame): out_rot (F, 3, 3), out_pos (F, 3) [m]."""
    tip_poses(parent, rotation, position, axis, source, mult, offset, tip_joint, tip_rotation, tip_position, q,
              o_rot, o_pos, out_rot, out_pos)  # fmt: skip
    for f in range(len(tip_joint)):
        p0, p1, p2 = out_pos[f, 0] - origin[0], out_pos[f, 1] - origin[1], out_pos[f, 2] - origin[2]
        for r in range(3):
            out_pos[f, r] = r_t[r, 0] * p0 + r_t[r, 1] * p1 + r_t[r, 2] * p2
        for c in range(3):
            m0, m1, m2 = out_rot[f, 0, c], out_rot[f, 1, c], out_rot[f, 2, c]
            for r in range(3):
                out_rot[f, r, c] = r_t[r, 0] * m0 + r_t[r, 1] * m1 + r_t[r, 2] * m2


@njit(**JIT)
def add_point_rate(parent, axis, source, mult, j, o_rot, o_pos, point, direction, scale, out):
    """out[k] += scale · direction · ∂point/∂q_k (nq,) [m/rad] for a point [m] fixed to joint j's body, root link's
    frame: the rate at which the point moves along `direction` per actuated joint (a coupled joint adds mult ×
    its rate to its driver's). What a distance's Jacobian is made of: n · (J_b p_b − J_a p_a)."""
    while j > 0:
        w0 = o_rot[j, 0, 0] * axis[j, 0] + o_rot[j, 0, 1] * axis[j, 1] + o_rot[j, 0, 2] * axis[j, 2]
        w1 = o_rot[j, 1, 0] * axis[j, 0] + o_rot[j, 1, 1] * axis[j, 1] + o_rot[j, 1, 2] * axis[j, 2]
        w2 = o_rot[j, 2, 0] * axis[j, 0] + o_rot[j, 2, 1] * axis[j, 1] + o_rot[j, 2, 2] * axis[j, 2]
        r0, r1, r2 = point[0] - o_pos[j, 0], point[1] - o_pos[j, 1], point[2] - o_pos[j, 2]
        v = direction[0] * (w1 * r2 - w2 * r1) + direction[1] * (w2 * r0 - w0 * r2) + direction[2] * (w0 * r1 - w1 * r0)
        out[source[j]] += scale * mult[j] * v
        j = parent[j]
