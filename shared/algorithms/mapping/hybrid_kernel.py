"""The hybrid mapping's IK inputs for one frame (eqs. 6-8 and the warm start; `mapper.py` documents them),
compiled: about forty small numpy operations a frame in Python, a few hundred floating-point operations here.
No fast-math, as in the other kernels: replays are exact.

`hybrid_ik` computes them from the TH tips at the joint map, lowers them into the IK's terms and solves the IK,
all in one compiled call: handed back to Python in between, the tips and the six input arrays were boxed, wrapped
in the terms' named tuples, checked, converted to plain tuples and unboxed again, with three dispatches instead of
one: ~16 µs an IK frame for no arithmetic (mapping README).

Numba's cache of `hybrid_ik` holds `ik_kernel.solve` compiled into it, and is keyed on this file alone (its path,
time stamp and size): an edit of ik_kernel.py that leaves this file as it was leaves a checkout's cached
`hybrid_ik` running the old IK (its results then differ from `ik_kernel.solve`'s, `tests/test_ik_terms.py`). Such
a change comes with one of this file's text: a pull gives a file a new time stamp only where its text changed.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shared.algorithms.mapping import ik_kernel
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
from shared.models.hands.tree import Joints, KinematicTree, TipFrames
from shared.models.hands.tree_kernel import JIT, hand_tip_poses

SMALL_ANGLE = 1e-8  # [rad] below this the rotation log is its first-order term
NEAR_HALF_TURN = 1e-6  # [-] sin θ below this near θ = π: the axis comes from the rotation's symmetric part


@njit(**JIT)
def _log3(r):
    """The rotation vector (3,) of the rotation r (3, 3), θ ∈ [0, π]. θ from atan2 of the skew part's norm (sin θ)
    and the trace (cos θ): acos alone loses half the digits near π, where the blend still needs the axis."""
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    sin = 0.5 * math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    cos = 0.5 * (r[0, 0] + r[1, 1] + r[2, 2] - 1.0)
    theta = math.atan2(sin, cos)
    if theta < SMALL_ANGLE:
        return 0.5 * v
    if sin > NEAR_HALF_TURN or cos > 0.0:
        return (theta / (2.0 * sin)) * v
    # θ near π: the axis from the symmetric part, r + rᵀ = 2 cos θ I + 2 (1 − cos θ) a aᵀ; its sign from v.
    cos = min(max(cos, -1.0), 1.0)
    axis = np.empty(3)
    for i in range(3):
        axis[i] = math.sqrt(max((r[i, i] - cos) / (1.0 - cos), 0.0))
    big = 0
    for i in range(1, 3):
        if axis[i] > axis[big]:
            big = i
    for i in range(3):
        if i != big:
            axis[i] = math.copysign(axis[i], (r[i, big] + r[big, i]))
    if v[big] < 0.0:
        axis = -axis
    return theta * axis


@njit(**JIT)
def _exp3(w):
    """The rotation (3, 3) of the rotation vector w (3,) (Rodrigues)."""
    theta = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    out = np.eye(3)
    if theta < SMALL_ANGLE:
        out[0, 1], out[0, 2], out[1, 2] = -w[2], w[1], -w[0]
        out[1, 0], out[2, 0], out[2, 1] = w[2], -w[1], w[0]
        return out
    x, y, z = w[0] / theta, w[1] / theta, w[2] / theta
    c, s = math.cos(theta), math.sin(theta)
    t = 1.0 - c
    out[0, 0], out[0, 1], out[0, 2] = c + t * x * x, t * x * y - s * z, t * x * z + s * y
    out[1, 0], out[1, 1], out[1, 2] = t * x * y + s * z, c + t * y * y, t * y * z - s * x
    out[2, 0], out[2, 1], out[2, 2] = t * x * z - s * y, t * y * z + s * x, c + t * z * z
    return out


@njit(**JIT)
def blend(a, b, t):
    """Geodesic interpolation from the rotation a (t = 0) to b (t = 1), both (3, 3): a exp(t log(aᵀ b))."""
    return a @ _exp3(t * _log3(a.T @ b))


@njit(**JIT)
def hybrid_inputs(q_q, th_pos, th_rot, ph_pos, ph_rot, k, thumb_target, offsets, sources, thumb, ph_thumb, warm,
                  has_warm, groups, group_start, posture_weight, weight_eps, weight_min):  # fmt: skip
    """The IK's inputs for the gains k (F,) > 0 somewhere: (q0, base (F, 3), coupling (F,), rotation (F, 3, 3),
    posture weight (F,), task weight (F,)), from the joint map q_q, the TH tips there (th_pos, th_rot), the PH
    tips (ph_pos, ph_rot; `sources` each TH finger's PH finger), the realization's thumb target and finger
    offsets, and the warm start (the previous command, if `has_warm`); see `Mapper._solve`."""
    n_f = len(k)
    base = np.empty((n_f, 3))
    coupling = np.empty(n_f)
    rotation = np.empty((n_f, 3, 3))
    for f in range(n_f):
        kf = k[f]
        for d in range(3):
            if f == thumb:
                base[f, d] = (1.0 - kf) * th_pos[f, d] + kf * thumb_target[d]
            else:
                base[f, d] = (1.0 - kf) * th_pos[f, d] + kf * offsets[f, d]
        coupling[f] = 0.0 if f == thumb else kf
        # o_input: o_Q blended geodesically towards o_map by k.
        if kf >= 1.0:
            rotation[f] = ph_rot[sources[f]]
        elif kf > 0.0:
            rotation[f] = blend(th_rot[f], ph_rot[sources[f]], kf)
        else:
            rotation[f] = th_rot[f]
    q0 = q_q.copy()
    if has_warm:  # the active fingers start from the previous command
        for f in range(n_f):
            if k[f] > 0.0:
                for g in range(group_start[f], group_start[f + 1]):
                    q0[groups[g]] = warm[groups[g]]
    pw = np.empty(n_f)
    for f in range(n_f):
        pw[f] = posture_weight * (1.0 - k[f])
    # Task weights: by how near each PH finger is to the PH thumb, relative to the nearest.
    dist = np.empty(n_f)
    nearest = np.inf
    for f in range(n_f):
        if f == thumb:
            continue
        s = 0.0
        for d in range(3):
            e = ph_pos[sources[f], d] - ph_pos[ph_thumb, d]
            s += e * e
        dist[f] = math.sqrt(s) + weight_eps
        nearest = min(nearest, dist[f])
    task_weight = np.empty(n_f)
    for f in range(n_f):
        task_weight[f] = 1.0 if f == thumb else max(nearest / dist[f], weight_min)
    return q0, base, coupling, rotation, pw, task_weight


@njit(**JIT)
def hybrid_ik(q_q, ph_pos, ph_rot, k, thumb_target, offsets, sources, thumb, ph_thumb, warm, has_warm, posture_weight,
              weight_eps, weight_min, hand, frame_step, orientation_weight, settings):  # fmt: skip
    """One frame's IK from the hybrid mapping's inputs: the TH tips at the joint map q_q (`hand_tip_poses`, as
    `TipKinematics.poses`), `hybrid_inputs` (the other arguments as there), lowered into the terms of
    `ik_terms.IKProblem` (active fingers k > 0, the posture pull towards q_q) and solved by `ik_kernel.solve`.
    `hand`: the IK's fixed part as plain tuples (`FingertipIK.plain_hand`); `frame_step` [rad],
    `orientation_weight` [-]; `settings` an `IKSettings` as a plain tuple. Returns (q, target, position_error,
    orientation_error, iterations, converged) as `FingertipIK.solve`, then the orientation input (F, 3, 3)."""
    (joints, tips), fingers, frame, lower, upper = hand
    cols, start = fingers
    tree, hand_frame = KinematicTree(Joints(*joints), TipFrames(*tips)), HandFrame(*frame)
    n_joints, n_tips = len(tree.joints.parent), len(tree.tips.joint)
    th_pos, th_rot = np.empty((n_tips, 3)), np.empty((n_tips, 3, 3))
    o_rot, o_pos = np.empty((n_joints, 3, 3)), np.empty((n_joints, 3))
    j, t = tree.joints, tree.tips
    hand_tip_poses(j.parent, j.rotation, j.position, j.axis, j.source, j.mult, j.offset, t.joint, t.rotation,
                   t.position, hand_frame.rotation, hand_frame.origin, q_q, o_rot, o_pos, th_rot, th_pos)  # fmt: skip
    q0, base, coupling, rotation, pw, task_weight = hybrid_inputs(
        q_q, th_pos, th_rot, ph_pos, ph_rot, k, thumb_target, offsets, sources, thumb, ph_thumb, warm, has_warm,
        cols, start, posture_weight, weight_eps, weight_min,
    )  # fmt: skip
    problem = IKProblem(
        tree,
        FingerJoints(cols, start),
        hand_frame,
        JointLimits(lower, upper, frame_step),
        q0,
        FingertipPositions(k > 0.0, base, task_weight),
        ThumbCoupling(coupling, thumb),
        FingertipOrientations(rotation, orientation_weight),
        PostureTask(q_q, pw),
    )
    q, target, pos_err, rot_err, iterations, converged = ik_kernel.solve(problem, IKSettings(*settings))
    return q, target, pos_err, rot_err, iterations, converged, rotation
