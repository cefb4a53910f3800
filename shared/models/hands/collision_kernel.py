"""Signed distances between a hand's collision shapes, compiled (Numba, no fast-math, like `tree_kernel`).

A shape is a capsule (a segment swept by a sphere; a sphere is a capsule of length 0) or a box. Distances are
signed (negative: the depth of the overlap) and come with witness points and the unit normal from the first
shape towards the second, which is what a distance's Jacobian needs: d' = n · (v_b(p_b) − v_a(p_a)). Shapes are
placed on the joint frames `tree_kernel.forward` computes; everything is in the URDF root link's frame.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shared.models.hands.tree_kernel import JIT

CAPSULE, BOX = 0, 1
GOLDEN_STEPS = 48  # golden-section steps along a capsule's axis against a box: 0.618^48 ≈ 1e-10 of its length
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


@njit(**JIT)
def _to_world(o_rot, o_pos, j, local, out):
    for r in range(3):
        out[r] = o_pos[j, r] + o_rot[j, r, 0] * local[0] + o_rot[j, r, 1] * local[1] + o_rot[j, r, 2] * local[2]


@njit(**JIT)
def _clamp01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit(**JIT)
def segment_closest(p1, q1, p2, q2, c1, c2):
    """Closest points c1 on segment p1q1 and c2 on p2q2 (Ericson, Real-Time Collision Detection 5.1.9)."""
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = d1[0] * d1[0] + d1[1] * d1[1] + d1[2] * d1[2]
    e = d2[0] * d2[0] + d2[1] * d2[1] + d2[2] * d2[2]
    f = d2[0] * r[0] + d2[1] * r[1] + d2[2] * r[2]
    eps = 1e-18
    if a <= eps and e <= eps:
        s = t = 0.0
    elif a <= eps:
        s = 0.0
        t = _clamp01(f / e)
    else:
        c = d1[0] * r[0] + d1[1] * r[1] + d1[2] * r[2]
        if e <= eps:
            t = 0.0
            s = _clamp01(-c / a)
        else:
            b = d1[0] * d2[0] + d1[1] * d2[1] + d1[2] * d2[2]
            denom = a * e - b * b
            s = _clamp01((b * f - c * e) / denom) if denom > eps * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = _clamp01(-c / a)
            elif t > 1.0:
                t = 1.0
                s = _clamp01((b - c) / a)
    for i in range(3):
        c1[i] = p1[i] + d1[i] * s
        c2[i] = p2[i] + d2[i] * t


@njit(**JIT)
def _box_sdf(x, half):
    """Signed distance [m] of the point x (box frame) to the box of half extents `half`."""
    outside = 0.0
    inside = -1e300
    for i in range(3):
        v = abs(x[i]) - half[i]
        if v > 0.0:
            outside += v * v
        if v > inside:
            inside = v
    return math.sqrt(outside) if outside > 0.0 else inside


@njit(**JIT)
def _segment_box(p0, p1, half, x, surface, normal):
    """The point x of segment p0p1 nearest (signed) to the box, the box surface point facing it and the unit
    normal from the box towards x, all in the box's frame; returns the signed distance [m]. The box's signed
    distance is convex, so along the segment it has one minimum: golden-section search finds it."""
    lo, hi = 0.0, 1.0
    m1 = hi - _INV_PHI * (hi - lo)
    m2 = lo + _INV_PHI * (hi - lo)
    for i in range(3):
        x[i] = p0[i] + (p1[i] - p0[i]) * m1
    f1 = _box_sdf(x, half)
    for i in range(3):
        x[i] = p0[i] + (p1[i] - p0[i]) * m2
    f2 = _box_sdf(x, half)
    for _ in range(GOLDEN_STEPS):
        if f1 <= f2:
            hi, m2, f2 = m2, m1, f1
            m1 = hi - _INV_PHI * (hi - lo)
            for i in range(3):
                x[i] = p0[i] + (p1[i] - p0[i]) * m1
            f1 = _box_sdf(x, half)
        else:
            lo, m1, f1 = m1, m2, f2
            m2 = lo + _INV_PHI * (hi - lo)
            for i in range(3):
                x[i] = p0[i] + (p1[i] - p0[i]) * m2
            f2 = _box_sdf(x, half)
    # The ends too: the minimum of a convex function on [0, 1] may sit on an end the search only approaches.
    best_t, best = (m1, f1) if f1 <= f2 else (m2, f2)
    for t in (0.0, 1.0):
        for i in range(3):
            x[i] = p0[i] + (p1[i] - p0[i]) * t
        f = _box_sdf(x, half)
        if f < best:
            best_t, best = t, f
    for i in range(3):
        x[i] = p0[i] + (p1[i] - p0[i]) * best_t
    outside = False
    for i in range(3):
        if abs(x[i]) > half[i]:
            outside = True
    if outside:
        norm = 0.0
        for i in range(3):
            surface[i] = min(max(x[i], -half[i]), half[i])
            normal[i] = x[i] - surface[i]
            norm += normal[i] * normal[i]
        norm = math.sqrt(norm)
        for i in range(3):
            normal[i] /= norm
    else:  # inside: out through the nearest face
        face, depth = 0, -1e300
        for i in range(3):
            v = abs(x[i]) - half[i]
            if v > depth:
                face, depth = i, v
        for i in range(3):
            surface[i] = x[i]
            normal[i] = 0.0
        sign = 1.0 if x[face] >= 0.0 else -1.0
        surface[face] = sign * half[face]
        normal[face] = sign
    return best


@njit(**JIT)
def _any_normal(d, out):
    """A unit vector normal to d (or x if d is zero): the direction of a contact whose centres coincide."""
    ax, ay, az = abs(d[0]), abs(d[1]), abs(d[2])
    if ax <= ay and ax <= az:
        e0, e1, e2 = 1.0, 0.0, 0.0
    elif ay <= az:
        e0, e1, e2 = 0.0, 1.0, 0.0
    else:
        e0, e1, e2 = 0.0, 0.0, 1.0
    out[0] = d[1] * e2 - d[2] * e1
    out[1] = d[2] * e0 - d[0] * e2
    out[2] = d[0] * e1 - d[1] * e0
    n = math.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
    if n < 1e-300:
        out[0], out[1], out[2] = 1.0, 0.0, 0.0
    else:
        for i in range(3):
            out[i] /= n


@njit(**JIT)
def pair_distance(kind, joint, seg, radius, rot, half, o_rot, o_pos, a, b, pa, pb, normal, work, cutoff=math.inf):
    """Signed distance [m] between shapes a and b (box first, if either is one; never two boxes) at the joint
    frames (o_rot, o_pos) of `tree_kernel.forward`; pa, pb (3,) the witness points (a capsule's on its axis, a
    box's on its surface), normal (3,) unit from a towards b, root link's frame. `work` (12, 3) scratch: the
    kernel allocates nothing (an allocation costs as much as a pair's arithmetic). A box pair farther than
    `cutoff` [m] may return a lower bound above it instead, witnesses unset (the search along the axis is the
    costly part, and the box's bounding sphere rarely rules a palm's pair out)."""
    a0, a1, b0, b1 = work[0], work[1], work[2], work[3]
    _to_world(o_rot, o_pos, joint[b], seg[b, 0], b0)
    _to_world(o_rot, o_pos, joint[b], seg[b, 1], b1)
    if kind[a] == CAPSULE:
        _to_world(o_rot, o_pos, joint[a], seg[a, 0], a0)
        _to_world(o_rot, o_pos, joint[a], seg[a, 1], a1)
        segment_closest(a0, a1, b0, b1, pa, pb)
        dist = 0.0
        for i in range(3):
            normal[i] = pb[i] - pa[i]
            dist += normal[i] * normal[i]
        dist = math.sqrt(dist)
        if dist > 1e-12:
            for i in range(3):
                normal[i] /= dist
        else:
            for i in range(3):
                a1[i] -= a0[i]
            _any_normal(a1, normal)
        return dist - radius[a] - radius[b]
    # box a: b's axis in the box frame (box axes in the root frame: o_rot[joint] · rot)
    ja = joint[a]
    r = work[4:7]
    for i in range(3):
        for c in range(3):
            r[i, c] = o_rot[ja, i, 0] * rot[a, 0, c] + o_rot[ja, i, 1] * rot[a, 1, c] + o_rot[ja, i, 2] * rot[a, 2, c]
    centre = work[7]
    _to_world(o_rot, o_pos, ja, seg[a, 0], centre)
    l0, l1 = work[8], work[9]
    for c in range(3):
        l0[c] = r[0, c] * (b0[0] - centre[0]) + r[1, c] * (b0[1] - centre[1]) + r[2, c] * (b0[2] - centre[2])
        l1[c] = r[0, c] * (b1[0] - centre[0]) + r[1, c] * (b1[1] - centre[1]) + r[2, c] * (b1[2] - centre[2])
    x, surface, n_local = work[10], work[11], a0  # a0 is free: a box has no axis
    if cutoff < math.inf:  # the signed distance is 1-Lipschitz: at the midpoint, less half the length, it bounds
        length = 0.0
        for i in range(3):
            x[i] = 0.5 * (l0[i] + l1[i])
            length += (l1[i] - l0[i]) ** 2
        bound = _box_sdf(x, half[a]) - 0.5 * math.sqrt(length) - radius[b]
        if bound > cutoff:
            return bound
    d = _segment_box(l0, l1, half[a], x, surface, n_local)
    for i in range(3):
        pa[i] = centre[i] + r[i, 0] * surface[0] + r[i, 1] * surface[1] + r[i, 2] * surface[2]
        pb[i] = centre[i] + r[i, 0] * x[0] + r[i, 1] * x[1] + r[i, 2] * x[2]
        normal[i] = r[i, 0] * n_local[0] + r[i, 1] * n_local[1] + r[i, 2] * n_local[2]
    return d - radius[b]


@njit(**JIT)
def bounds_apart(joint, bound_c, bound_r, o_rot, o_pos, a, b):
    """Distance [m] between the bounding spheres of shapes a and b (a lower bound of their distance)."""
    ja, jb, ca, cb = joint[a], joint[b], bound_c[a], bound_c[b]
    d2 = 0.0
    for r in range(3):
        xa = o_pos[ja, r] + o_rot[ja, r, 0] * ca[0] + o_rot[ja, r, 1] * ca[1] + o_rot[ja, r, 2] * ca[2]
        xb = o_pos[jb, r] + o_rot[jb, r, 0] * cb[0] + o_rot[jb, r, 1] * cb[1] + o_rot[jb, r, 2] * cb[2]
        d2 += (xa - xb) * (xa - xb)
    return math.sqrt(d2) - bound_r[a] - bound_r[b]


@njit(**JIT)
def pair_distances(kind, joint, seg, radius, rot, half, pairs, o_rot, o_pos, out):
    """Signed distance [m] of every pair (P, 2) of shapes at the joint frames of `tree_kernel.forward`: out (P,)."""
    pa, pb, n, work = np.empty(3), np.empty(3), np.empty(3), np.empty((12, 3))
    for p in range(len(pairs)):
        a, b = pairs[p, 0], pairs[p, 1]
        out[p] = pair_distance(kind, joint, seg, radius, rot, half, o_rot, o_pos, a, b, pa, pb, n, work)
