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
def _world(o_rot, o_pos, j, v0, v1, v2):
    """The point (v0, v1, v2) of joint j's frame in the root link's frame, as scalars."""
    return (
        o_pos[j, 0] + o_rot[j, 0, 0] * v0 + o_rot[j, 0, 1] * v1 + o_rot[j, 0, 2] * v2,
        o_pos[j, 1] + o_rot[j, 1, 0] * v0 + o_rot[j, 1, 1] * v1 + o_rot[j, 1, 2] * v2,
        o_pos[j, 2] + o_rot[j, 2, 0] * v0 + o_rot[j, 2, 1] * v1 + o_rot[j, 2, 2] * v2,
    )


@njit(**JIT)
def _clamp01(x):
    return 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)


@njit(**JIT)
def _segment_params(p10, p11, p12, d10, d11, d12, p20, p21, p22, d20, d21, d22):
    """(s, t) of the closest points p1 + s d1, p2 + t d2 of two segments (Ericson, Real-Time Collision Detection
    5.1.9), in scalars: kernels on a handful of floats spend more on array views than on arithmetic."""
    r0, r1, r2 = p10 - p20, p11 - p21, p12 - p22
    a = d10 * d10 + d11 * d11 + d12 * d12
    e = d20 * d20 + d21 * d21 + d22 * d22
    f = d20 * r0 + d21 * r1 + d22 * r2
    eps = 1e-18
    if a <= eps and e <= eps:
        return 0.0, 0.0
    if a <= eps:
        return 0.0, _clamp01(f / e)
    c = d10 * r0 + d11 * r1 + d12 * r2
    if e <= eps:
        return _clamp01(-c / a), 0.0
    b = d10 * d20 + d11 * d21 + d12 * d22
    denom = a * e - b * b
    s = _clamp01((b * f - c * e) / denom) if denom > eps * a * e else 0.0
    t = (b * s + f) / e
    if t < 0.0:
        return _clamp01(-c / a), 0.0
    if t > 1.0:
        return _clamp01((b - c) / a), 1.0
    return s, t


@njit(**JIT)
def segment_closest(p1, q1, p2, q2, c1, c2):
    """Closest points c1 on segment p1q1 and c2 on p2q2 (3,) [m]."""
    d10, d11, d12 = q1[0] - p1[0], q1[1] - p1[1], q1[2] - p1[2]
    d20, d21, d22 = q2[0] - p2[0], q2[1] - p2[1], q2[2] - p2[2]
    s, t = _segment_params(p1[0], p1[1], p1[2], d10, d11, d12, p2[0], p2[1], p2[2], d20, d21, d22)
    c1[0], c1[1], c1[2] = p1[0] + d10 * s, p1[1] + d11 * s, p1[2] + d12 * s
    c2[0], c2[1], c2[2] = p2[0] + d20 * t, p2[1] + d21 * t, p2[2] + d22 * t


@njit(**JIT)
def _box_sdf(x0, x1, x2, h0, h1, h2):
    """Signed distance [m] of the point x (box frame) to the box of half extents h."""
    outside = 0.0
    v0, v1, v2 = abs(x0) - h0, abs(x1) - h1, abs(x2) - h2
    if v0 > 0.0:
        outside += v0 * v0
    if v1 > 0.0:
        outside += v1 * v1
    if v2 > 0.0:
        outside += v2 * v2
    return math.sqrt(outside) if outside > 0.0 else max(v0, v1, v2)


@njit(**JIT)
def _segment_box(p0, p1, p2, e0, e1, e2, h0, h1, h2):
    """(t, signed distance [m]) of the point p + t (e − p), t in [0, 1], of a segment nearest (signed) to the box
    of half extents h, all in the box's frame. The box's signed distance is convex, so along the segment it has
    one minimum: golden-section search finds it."""
    lo, hi = 0.0, 1.0
    d0, d1, d2 = e0 - p0, e1 - p1, e2 - p2
    m1 = hi - _INV_PHI * (hi - lo)
    m2 = lo + _INV_PHI * (hi - lo)
    f1 = _box_sdf(p0 + d0 * m1, p1 + d1 * m1, p2 + d2 * m1, h0, h1, h2)
    f2 = _box_sdf(p0 + d0 * m2, p1 + d1 * m2, p2 + d2 * m2, h0, h1, h2)
    for _ in range(GOLDEN_STEPS):
        if f1 <= f2:
            hi, m2, f2 = m2, m1, f1
            m1 = hi - _INV_PHI * (hi - lo)
            f1 = _box_sdf(p0 + d0 * m1, p1 + d1 * m1, p2 + d2 * m1, h0, h1, h2)
        else:
            lo, m1, f1 = m1, m2, f2
            m2 = lo + _INV_PHI * (hi - lo)
            f2 = _box_sdf(p0 + d0 * m2, p1 + d1 * m2, p2 + d2 * m2, h0, h1, h2)
    # The ends too: the minimum of a convex function on [0, 1] may sit on an end the search only approaches.
    best_t, best = (m1, f1) if f1 <= f2 else (m2, f2)
    f = _box_sdf(p0 + d0 * 0.0, p1 + d1 * 0.0, p2 + d2 * 0.0, h0, h1, h2)
    if f < best:
        best_t, best = 0.0, f
    f = _box_sdf(p0 + d0 * 1.0, p1 + d1 * 1.0, p2 + d2 * 1.0, h0, h1, h2)
    if f < best:
        best_t, best = 1.0, f
    return best_t, best


@njit(**JIT)
def _any_normal(d0, d1, d2):
    """A unit vector normal to d (or x if d is zero): the direction of a contact whose centres coincide."""
    ax, ay, az = abs(d0), abs(d1), abs(d2)
    if ax <= ay and ax <= az:
        e0, e1, e2 = 1.0, 0.0, 0.0
    elif ay <= az:
        e0, e1, e2 = 0.0, 1.0, 0.0
    else:
        e0, e1, e2 = 0.0, 0.0, 1.0
    o0, o1, o2 = d1 * e2 - d2 * e1, d2 * e0 - d0 * e2, d0 * e1 - d1 * e0
    n = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    if n < 1e-300:
        return 1.0, 0.0, 0.0
    return o0 / n, o1 / n, o2 / n


@njit(**JIT)
def capsule_distance(joint, seg, radius, o_rot, o_pos, a, b, pa, pb, normal):
    """`pair_distance` of two capsules."""
    a00, a01, a02 = _world(o_rot, o_pos, joint[a], seg[a, 0, 0], seg[a, 0, 1], seg[a, 0, 2])
    a10, a11, a12 = _world(o_rot, o_pos, joint[a], seg[a, 1, 0], seg[a, 1, 1], seg[a, 1, 2])
    b00, b01, b02 = _world(o_rot, o_pos, joint[b], seg[b, 0, 0], seg[b, 0, 1], seg[b, 0, 2])
    b10, b11, b12 = _world(o_rot, o_pos, joint[b], seg[b, 1, 0], seg[b, 1, 1], seg[b, 1, 2])
    da0, da1, da2 = a10 - a00, a11 - a01, a12 - a02
    db0, db1, db2 = b10 - b00, b11 - b01, b12 - b02
    s, t = _segment_params(a00, a01, a02, da0, da1, da2, b00, b01, b02, db0, db1, db2)
    pa[0], pa[1], pa[2] = a00 + da0 * s, a01 + da1 * s, a02 + da2 * s
    pb[0], pb[1], pb[2] = b00 + db0 * t, b01 + db1 * t, b02 + db2 * t
    n0, n1, n2 = pb[0] - pa[0], pb[1] - pa[1], pb[2] - pa[2]
    dist = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    if dist > 1e-12:
        normal[0], normal[1], normal[2] = n0 / dist, n1 / dist, n2 / dist
    else:
        normal[0], normal[1], normal[2] = _any_normal(da0, da1, da2)
    return dist - radius[a] - radius[b]


@njit(**JIT)
def pair_distance(kind, joint, seg, radius, rot, half, o_rot, o_pos, a, b, pa, pb, normal, cutoff=math.inf):
    """Signed distance [m] between shapes a and b (box first, if either is one; never two boxes) at the joint
    frames (o_rot, o_pos) of `tree_kernel.forward`; pa, pb (3,) the witness points (a capsule's on its axis, a
    box's on its surface), normal (3,) unit from a towards b, root link's frame. The kernel allocates nothing and
    works in scalars (an allocation or an array view costs as much as a pair's arithmetic). A box pair farther
    than `cutoff` [m] may return a lower bound above it instead, witnesses unset (the search along the axis is
    the costly part, and the box's bounding sphere rarely rules a palm's pair out). A loop over many pairs calls
    `capsule_distance` and `box_distance` itself: called through this one, a capsule pair costs 3× (0.29 µs
    against 0.1 on the Shadow hand's pairs; the compiler does not inline it)."""
    if kind[a] == CAPSULE:
        return capsule_distance(joint, seg, radius, o_rot, o_pos, a, b, pa, pb, normal)
    return box_distance(joint, seg, radius, rot, half, o_rot, o_pos, a, b, pa, pb, normal, cutoff)


@njit(**JIT)
def box_distance(joint, seg, radius, rot, half, o_rot, o_pos, a, b, pa, pb, normal, cutoff):
    """`pair_distance` of box a and capsule b (the box first, as there)."""
    # b's axis in the box frame (box axes in the root frame: r = o_rot[joint] · rot)
    ja = joint[a]
    r00, r01, r02 = _world_axis(o_rot, ja, rot, a, 0)
    r10, r11, r12 = _world_axis(o_rot, ja, rot, a, 1)
    r20, r21, r22 = _world_axis(o_rot, ja, rot, a, 2)
    c0, c1, c2 = _world(o_rot, o_pos, ja, seg[a, 0, 0], seg[a, 0, 1], seg[a, 0, 2])
    b00, b01, b02 = _world(o_rot, o_pos, joint[b], seg[b, 0, 0], seg[b, 0, 1], seg[b, 0, 2])
    b10, b11, b12 = _world(o_rot, o_pos, joint[b], seg[b, 1, 0], seg[b, 1, 1], seg[b, 1, 2])
    u0, u1, u2 = b00 - c0, b01 - c1, b02 - c2
    v0, v1, v2 = b10 - c0, b11 - c1, b12 - c2
    l00, l01, l02 = r00 * u0 + r10 * u1 + r20 * u2, r01 * u0 + r11 * u1 + r21 * u2, r02 * u0 + r12 * u1 + r22 * u2
    l10, l11, l12 = r00 * v0 + r10 * v1 + r20 * v2, r01 * v0 + r11 * v1 + r21 * v2, r02 * v0 + r12 * v1 + r22 * v2
    h0, h1, h2 = half[a, 0], half[a, 1], half[a, 2]
    if cutoff < math.inf:  # the signed distance is 1-Lipschitz: at the midpoint, less half the length, it bounds
        e0, e1, e2 = l10 - l00, l11 - l01, l12 - l02
        length = e0**2 + e1**2 + e2**2
        mid = _box_sdf(0.5 * (l00 + l10), 0.5 * (l01 + l11), 0.5 * (l02 + l12), h0, h1, h2)
        bound = mid - 0.5 * math.sqrt(length) - radius[b]
        if bound > cutoff:
            return bound
    t, d = _segment_box(l00, l01, l02, l10, l11, l12, h0, h1, h2)
    x0, x1, x2 = l00 + (l10 - l00) * t, l01 + (l11 - l01) * t, l02 + (l12 - l02) * t
    # the box's surface point facing x and the unit normal from the box towards x, box frame
    if abs(x0) > h0 or abs(x1) > h1 or abs(x2) > h2:
        s0, s1, s2 = min(max(x0, -h0), h0), min(max(x1, -h1), h1), min(max(x2, -h2), h2)
        n0, n1, n2 = x0 - s0, x1 - s1, x2 - s2
        norm = math.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
        n0, n1, n2 = n0 / norm, n1 / norm, n2 / norm
    else:  # inside: out through the nearest face
        s0, s1, s2 = x0, x1, x2
        n0 = n1 = n2 = 0.0
        depth0, depth1, depth2 = abs(x0) - h0, abs(x1) - h1, abs(x2) - h2
        if depth0 >= depth1 and depth0 >= depth2:
            n0 = 1.0 if x0 >= 0.0 else -1.0
            s0 = n0 * h0
        elif depth1 >= depth2:
            n1 = 1.0 if x1 >= 0.0 else -1.0
            s1 = n1 * h1
        else:
            n2 = 1.0 if x2 >= 0.0 else -1.0
            s2 = n2 * h2
    pa[0] = c0 + r00 * s0 + r01 * s1 + r02 * s2
    pa[1] = c1 + r10 * s0 + r11 * s1 + r12 * s2
    pa[2] = c2 + r20 * s0 + r21 * s1 + r22 * s2
    pb[0] = c0 + r00 * x0 + r01 * x1 + r02 * x2
    pb[1] = c1 + r10 * x0 + r11 * x1 + r12 * x2
    pb[2] = c2 + r20 * x0 + r21 * x1 + r22 * x2
    normal[0] = r00 * n0 + r01 * n1 + r02 * n2
    normal[1] = r10 * n0 + r11 * n1 + r12 * n2
    normal[2] = r20 * n0 + r21 * n1 + r22 * n2
    return d - radius[b]


@njit(**JIT)
def _world_axis(o_rot, j, rot, a, i):
    """Row i of the root-frame rotation o_rot[j] · rot[a] (box a's axes in the root link's frame)."""
    return (
        o_rot[j, i, 0] * rot[a, 0, 0] + o_rot[j, i, 1] * rot[a, 1, 0] + o_rot[j, i, 2] * rot[a, 2, 0],
        o_rot[j, i, 0] * rot[a, 0, 1] + o_rot[j, i, 1] * rot[a, 1, 1] + o_rot[j, i, 2] * rot[a, 2, 1],
        o_rot[j, i, 0] * rot[a, 0, 2] + o_rot[j, i, 1] * rot[a, 1, 2] + o_rot[j, i, 2] * rot[a, 2, 2],
    )


@njit(**JIT)
def shape_bounds(kind, joint, seg, radius, rot, half, bound_c, o_rot, o_pos, out):
    """Every shape's bounding volumes in the root link's frame, for `bounds_apart`: out (S, 9) [m], its bounding
    sphere's centre (0:3) and its axis-aligned bounding box, lower (3:6) and upper (6:9) corners."""
    for s in range(len(joint)):
        j = joint[s]
        out[s, 0], out[s, 1], out[s, 2] = _world(o_rot, o_pos, j, bound_c[s, 0], bound_c[s, 1], bound_c[s, 2])
        if kind[s] == CAPSULE:
            e00, e01, e02 = _world(o_rot, o_pos, j, seg[s, 0, 0], seg[s, 0, 1], seg[s, 0, 2])
            e10, e11, e12 = _world(o_rot, o_pos, j, seg[s, 1, 0], seg[s, 1, 1], seg[s, 1, 2])
            r = radius[s]
            out[s, 3], out[s, 4], out[s, 5] = min(e00, e10) - r, min(e01, e11) - r, min(e02, e12) - r
            out[s, 6], out[s, 7], out[s, 8] = max(e00, e10) + r, max(e01, e11) + r, max(e02, e12) + r
        else:  # a box: its centre ± the extent of its turned half sides along each root axis
            c0, c1, c2 = _world(o_rot, o_pos, j, seg[s, 0, 0], seg[s, 0, 1], seg[s, 0, 2])
            for i in range(3):
                a0, a1, a2 = _world_axis(o_rot, j, rot, s, i)
                reach = abs(a0) * half[s, 0] + abs(a1) * half[s, 1] + abs(a2) * half[s, 2]
                centre = c0 if i == 0 else (c1 if i == 1 else c2)
                out[s, 3 + i] = centre - reach
                out[s, 6 + i] = centre + reach


@njit(**JIT)
def bounds_apart(bound_r, bounds, a, b, enough=math.inf):
    """A lower bound [m] of the distance between shapes a and b, from their bounding volumes (`shape_bounds`):
    the larger of their bounding boxes' widest gap along a root axis and their bounding spheres' distance (the
    spheres of long capsules side by side, fingers, overlap where their boxes do not); the boxes' gap alone
    where that is `enough` [m] already."""
    gap = max(
        bounds[b, 3] - bounds[a, 6],
        bounds[a, 3] - bounds[b, 6],
        bounds[b, 4] - bounds[a, 7],
        bounds[a, 4] - bounds[b, 7],
        bounds[b, 5] - bounds[a, 8],
        bounds[a, 5] - bounds[b, 8],
    )
    if gap >= enough:
        return gap
    d0, d1, d2 = bounds[a, 0] - bounds[b, 0], bounds[a, 1] - bounds[b, 1], bounds[a, 2] - bounds[b, 2]
    return max(gap, math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - bound_r[a] - bound_r[b])


@njit(**JIT)
def pair_distances(kind, joint, seg, radius, rot, half, pairs, o_rot, o_pos, out):
    """Signed distance [m] of every pair (P, 2) of shapes at the joint frames of `tree_kernel.forward`: out (P,)."""
    pa, pb, n = np.empty(3), np.empty(3), np.empty(3)
    for p in range(len(pairs)):
        a, b = pairs[p, 0], pairs[p, 1]
        out[p] = pair_distance(kind, joint, seg, radius, rot, half, o_rot, o_pos, a, b, pa, pb, n)
