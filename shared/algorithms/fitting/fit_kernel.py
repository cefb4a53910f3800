"""The fit's per-digit kernels in plain floats: the closed-form start from bone directions, the Gauss–Newton
steps within the limits, the points, tips and tip Jacobians.

Same kinematics as `chains` (which documents them and is tested against Pinocchio), written out per digit in
Python floats: on this project's machines a numpy call costs about as much as fifty float operations, and a
digit's whole step is a few hundred. `fit_finger` / `fit_thumb` return the fitted angles together with the
points, cost and distances of their last evaluation, so that the fitter evaluates no chain twice.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

AXIS_WEIGHT = 1 / 0.03  # [1/m] weight of the flexion axis against the first bone in a digit's azimuth
UNDEFINED2 = 0.005**2  # [m²] below this the azimuth is undefined: the previous frame's is kept

Vec = tuple[float, float, float]  # a point or vector (3,) [m] that a kernel returns
# A point or vector (3,) [m] that a kernel takes: a tuple, or a row of the fitter's nested lists (only indexed).
Point = Sequence[float]


def start_angles(base: Point, p1: Point, p2: Point, p3: Point, thumb: bool, previous_azimuth: float) -> list[float]:
    """[a, t1, t2, t3] [rad] of one digit from its bone directions (palm frame points [m]); limits not applied.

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
    t1 = math.atan2(b0z, al0)
    t2 = math.atan2(al0 * b1z - b0z * al1, al0 * al1 + b0z * b1z)
    if thumb:
        n1 = math.hypot(al1, b1z) or 1.0
        t3 = math.atan2(b2x * ca - b2y * sa, (al1 * al2 + b1z * b2z) / n1)
    else:
        t3 = math.atan2(al1 * b2z - b1z * al2, al1 * al2 + b1z * b2z)
    return [a, t1, t2, t3]


def clamp_start(q: list[float], lo: list[float], hi: list[float], thumb: bool) -> list[float]:
    """`start_angles` within the limits, base to tip: a flexion's clamped excess goes to the next flexion."""
    a = min(max(q[0], lo[0]), hi[0])
    t1 = min(max(q[1], lo[1]), hi[1])
    carry = q[1] - t1
    t2 = min(max(q[2] + carry, lo[2]), hi[2])
    carry = 0.0 if thumb else carry + q[2] - t2
    t3 = min(max(q[3] + carry, lo[3]), hi[3])
    return [a, t1, t2, t3]


def digit_points(q: list[float], base: Point, lengths: Point, thumb: bool) -> list[Vec]:
    """The digit's three points after its base [m] at joints `q` [rad] (see `chains`)."""
    a, t1, t2, t3 = q
    sa, ca = math.sin(a), math.cos(a)
    l1, l2, l3 = lengths
    f2 = t1 + t2
    c1, s1, c2, s2 = math.cos(t1), math.sin(t1), math.cos(f2), math.sin(f2)
    r1, z1 = l1 * c1, l1 * s1
    r2, z2 = r1 + l2 * c2, z1 + l2 * s2
    if thumb:
        e, side = l3 * math.cos(t3), l3 * math.sin(t3)
        r3, z3 = r2 + e * c2, z2 + e * s2
    else:
        f3 = f2 + t3
        side = 0.0
        r3, z3 = r2 + l3 * math.cos(f3), z2 + l3 * math.sin(f3)
    bx, by, bz = base
    return [
        (bx + r1 * sa, by + r1 * ca, bz + z1),
        (bx + r2 * sa, by + r2 * ca, bz + z2),
        (bx + r3 * sa + side * ca, by + r3 * ca - side * sa, bz + z3),
    ]


def solve_spd(a: list[list[float]], b: list[float], free: list[int]) -> list[float]:
    """x with a[free, free] x[free] = b[free] and x = 0 elsewhere (a symmetric positive definite, ≤ 4×4).

    Cholesky in floats; a pivot that vanishes (a joint with no effect) gets a zero step.
    """
    n = len(free)
    x = [0.0] * len(b)
    if n == 1:
        (i,) = free
        d = a[i][i]
        x[i] = b[i] / d if d > 1e-30 else 0.0
        return x
    if n == 2:
        i, j = free
        aii, aij, ajj = a[i][i], a[i][j], a[j][j]
        det = aii * ajj - aij * aij
        if det > 1e-30:
            x[i], x[j] = (ajj * b[i] - aij * b[j]) / det, (aii * b[j] - aij * b[i]) / det
            return x
    if n == 3:
        i, j, k = free
        r = _solve3(a[i][i], a[i][j], a[i][k], a[j][j], a[j][k], a[k][k], b[i], b[j], b[k])
        x[i], x[j], x[k] = r
        return x
    if n == 0:
        return x
    m = [[a[i][j] for j in free] for i in free]
    y = [b[i] for i in free]
    for k in range(n):  # in-place LDLᵀ-free Cholesky: m's lower triangle becomes L
        d = m[k][k]
        for j in range(k):
            d -= m[k][j] * m[k][j]
        if d <= 1e-30:
            d = 1e30
        d = math.sqrt(d)
        m[k][k] = d
        for i in range(k + 1, n):
            s = m[i][k]
            for j in range(k):
                s -= m[i][j] * m[k][j]
            m[i][k] = s / d
    for i in range(n):
        s = y[i]
        for j in range(i):
            s -= m[i][j] * y[j]
        y[i] = s / m[i][i]
    for i in range(n - 1, -1, -1):
        s = y[i]
        for j in range(i + 1, n):
            s -= m[j][i] * y[j]
        y[i] = s / m[i][i]
    for i, k in enumerate(free):
        x[k] = y[i]
    return x


def _projected_step(
    q: list[float],
    step: list[float],
    a: list[list[float]],
    g: list[float],
    lo: list[float],
    hi: list[float],
    first: int,
) -> list[float]:
    """q − step within [lo, hi], `step` = a⁻¹g over the joints `first`…: joints the step pushes past a limit are
    held there and the others re-solved once (one active-set pass: the held joints' neighbours take up what they
    cannot do)."""
    n = len(q)
    held = [k for k in range(first, n) if not lo[k] <= q[k] - step[k] <= hi[k]]
    if not held:
        return [q[k] - step[k] if k >= first else q[k] for k in range(n)]
    rhs = list(g)
    fixed = {}
    for k in held:
        fixed[k] = d = q[k] - (lo[k] if q[k] - step[k] < lo[k] else hi[k])  # the step that reaches the limit
        for i in range(n):
            rhs[i] -= a[i][k] * d
    step = solve_spd(a, rhs, [k for k in range(first, n) if k not in fixed])
    for k, d in fixed.items():
        step[k] = d
    return [min(max(q[k] - step[k], lo[k]), hi[k]) if k >= first else q[k] for k in range(n)]


def _solve3(m11: float, m12: float, m13: float, m22: float, m23: float, m33: float, g1: float, g2: float, g3: float):
    """x of the symmetric 3×3 system m x = g (explicit inverse by cofactors)."""
    c11, c12, c13 = m22 * m33 - m23 * m23, m13 * m23 - m12 * m33, m12 * m23 - m13 * m22
    det = m11 * c11 + m12 * c12 + m13 * c13
    if not det > 0.0:
        return 0.0, 0.0, 0.0
    c22, c23, c33 = m11 * m33 - m13 * m13, m12 * m13 - m11 * m23, m11 * m22 - m12 * m12
    return (
        (c11 * g1 + c12 * g2 + c13 * g3) / det,
        (c12 * g1 + c22 * g2 + c23 * g3) / det,
        (c13 * g1 + c23 * g2 + c33 * g3) / det,
    )


def _solve4(m: list[list[float]], g: list[float]) -> list[float]:
    """x of the symmetric positive definite 4×4 system m x = g (Cholesky, unrolled)."""
    (a00, a01, a02, a03), (_, a11, a12, a13), (_, _, a22, a23), (_, _, _, a33) = m
    if not a00 > 0.0:
        return solve_spd(m, g, [0, 1, 2, 3])
    l00 = math.sqrt(a00)
    l10, l20, l30 = a01 / l00, a02 / l00, a03 / l00
    d = a11 - l10 * l10
    if not d > 0.0:
        return solve_spd(m, g, [0, 1, 2, 3])
    l11 = math.sqrt(d)
    l21, l31 = (a12 - l20 * l10) / l11, (a13 - l30 * l10) / l11
    d = a22 - l20 * l20 - l21 * l21
    if not d > 0.0:
        return solve_spd(m, g, [0, 1, 2, 3])
    l22 = math.sqrt(d)
    l32 = (a23 - l30 * l20 - l31 * l21) / l22
    d = a33 - l30 * l30 - l31 * l31 - l32 * l32
    if not d > 0.0:
        return solve_spd(m, g, [0, 1, 2, 3])
    l33 = math.sqrt(d)
    y0 = g[0] / l00
    y1 = (g[1] - l10 * y0) / l11
    y2 = (g[2] - l20 * y0 - l21 * y1) / l22
    y3 = (g[3] - l30 * y0 - l31 * y1 - l32 * y2) / l33
    x3 = y3 / l33
    x2 = (y2 - l32 * x3) / l22
    x1 = (y1 - l21 * x2 - l31 * x3) / l11
    x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00
    return [x0, x1, x2, x3]


def _score(points: list[Vec], p1: Point, p2: Point, p3: Point) -> tuple[float, list[float]]:
    """Sum of squared distances [m²] of a digit's three model `points` to its keypoints, and the three distances
    [m]."""
    (a, b, c), (d, e, f), (g, h, i) = points
    a, b, c = a - p1[0], b - p1[1], c - p1[2]
    d, e, f = d - p2[0], e - p2[1], f - p2[2]
    g, h, i = g - p3[0], h - p3[1], i - p3[2]
    e0, e1, e2 = a * a + b * b + c * c, d * d + e * e + f * f, g * g + h * h + i * i
    return e0 + e1 + e2, [math.sqrt(e0), math.sqrt(e1), math.sqrt(e2)]


def score(
    q: list[float], base: Point, p1: Point, p2: Point, p3: Point, lengths: Point, thumb: bool, ph: tuple[Point, Point]
):
    """The digit at joints `q` [rad] against its keypoints p1…p3 (palm frame [m]): (q, points, cost, distances,
    PH tip) as `fit_finger` returns them, with no step."""
    points = digit_points(q, base, lengths, thumb)
    return (q, points, *_score(points, p1, p2, p3), digit_tip(q, ph[0], ph[1], thumb))


def fit_finger(
    q: list[float],
    base: Point,
    p1: Point,
    p2: Point,
    p3: Point,
    lengths: Point,
    lo: list[float],
    hi: list[float],
    iterations: int,
    damping: float,
    ph: tuple[Point, Point],
) -> tuple[list[float], list[Vec], float, list[float], Vec]:
    """A finger's [a, t1, t2, t3] [rad] fitted from `q` to its PIP, DIP, tip keypoints p1…p3 (MCP `base`, palm
    frame [m]), with the fitted points [m], their cost (sum of squared distances [m²]) and distances [m], and the
    tip of the PH's own finger at those angles (`ph`: its base and lengths [m], as `digit_tip`).

    Each iteration sets the azimuth to its exact optimum for the current flexions (the points' along-distances ρ
    weight the targets: a = atan2 of Σ ρ_k T_k seen from above), then takes one Gauss–Newton step of the three
    flexions in the finger's plane (a 3×3 system: the azimuth and the flexions do not couple for a planar
    finger), within the limits; the azimuth is set once more at the end, and the points come from that last pass
    (no second evaluation of the chain).
    """
    a, t1, t2, t3 = q
    l1, l2, l3 = lengths
    bx, by, bz = base
    x0, y0, z0 = p1[0] - bx, p1[1] - by, p1[2] - bz
    x1, y1, z1 = p2[0] - bx, p2[1] - by, p2[2] - bz
    x2, y2, z2 = p3[0] - bx, p3[1] - by, p3[2] - bz
    lo0, lo1, lo2, lo3 = lo
    hi0, hi1, hi2, hi3 = hi
    cos, sin = math.cos, math.sin
    it = 0
    while True:
        f2 = t1 + t2
        f3 = f2 + t3
        c1, s1, c2, s2, c3, s3 = cos(t1), sin(t1), cos(f2), sin(f2), cos(f3), sin(f3)
        r0, h0 = l1 * c1, l1 * s1
        r1, h1 = r0 + l2 * c2, h0 + l2 * s2
        r2, h2 = r1 + l3 * c3, h1 + l3 * s3
        sx, sy = r0 * x0 + r1 * x1 + r2 * x2, r0 * y0 + r1 * y1 + r2 * y2
        if sx * sx + sy * sy > 1e-12:
            a = math.atan2(sx, sy)  # within the limits (if-chains: min/max calls cost more here)
            if a < lo0:
                a = lo0
            elif a > hi0:
                a = hi0
        sa, ca = sin(a), cos(a)
        if it == iterations:
            break
        it += 1
        e0u, e0z = r0 - (x0 * sa + y0 * ca), h0 - z0
        e1u, e1z = r1 - (x1 * sa + y1 * ca), h1 - z1
        e2u, e2z = r2 - (x2 * sa + y2 * ca), h2 - z2
        # ∂(along, height) of point k / ∂ flexion j = (−(h_k − h_pivot), r_k − r_pivot), pivots: MCP, PIP, DIP.
        # Rows: point 0 → (j1); point 1 → (j1, j2); point 2 → (j1, j2, j3).
        a01u, a01z = -h0, r0
        a11u, a11z, a12u, a12z = -h1, r1, -(h1 - h0), r1 - r0
        a21u, a21z, a22u, a22z, a23u, a23z = -h2, r2, -(h2 - h0), r2 - r0, -(h2 - h1), r2 - r1
        m11 = a01u * a01u + a01z * a01z + a11u * a11u + a11z * a11z + a21u * a21u + a21z * a21z + damping
        m12 = a11u * a12u + a11z * a12z + a21u * a22u + a21z * a22z
        m13 = a21u * a23u + a21z * a23z
        m22 = a12u * a12u + a12z * a12z + a22u * a22u + a22z * a22z + damping
        m23 = a22u * a23u + a22z * a23z
        m33 = a23u * a23u + a23z * a23z + damping
        g1 = a01u * e0u + a01z * e0z + a11u * e1u + a11z * e1z + a21u * e2u + a21z * e2z
        g2 = a12u * e1u + a12z * e1z + a22u * e2u + a22z * e2z
        g3 = a23u * e2u + a23z * e2z
        d1, d2, d3 = _solve3(m11, m12, m13, m22, m23, m33, g1, g2, g3)
        n1, n2, n3 = t1 - d1, t2 - d2, t3 - d3
        if lo1 <= n1 <= hi1 and lo2 <= n2 <= hi2 and lo3 <= n3 <= hi3:
            t1, t2, t3 = n1, n2, n3
        else:
            t1, t2, t3 = _limited_flexions(t1, t2, t3, n1, n2, n3, m11, m12, m13, m22, m23, m33, g1, g2, g3, lo, hi)
    u0x, u0y, u1x, u1y, u2x, u2y = bx + r0 * sa, by + r0 * ca, bx + r1 * sa, by + r1 * ca, bx + r2 * sa, by + r2 * ca
    u0z, u1z, u2z = bz + h0, bz + h1, bz + h2
    ex, ey, ez = u0x - p1[0], u0y - p1[1], u0z - p1[2]
    e0 = ex * ex + ey * ey + ez * ez
    ex, ey, ez = u1x - p2[0], u1y - p2[1], u1z - p2[2]
    e1 = ex * ex + ey * ey + ez * ez
    ex, ey, ez = u2x - p3[0], u2y - p3[1], u2z - p3[2]
    e2 = ex * ex + ey * ey + ez * ez
    (px, py, pz), (k1, k2, k3) = ph  # the PH's tip at the same angles (`digit_tip`'s arithmetic)
    r, h = k1 * c1 + k2 * c2, k1 * s1 + k2 * s2
    r, h = r + k3 * c3, h + k3 * s3
    return (
        [a, t1, t2, t3],
        [(u0x, u0y, u0z), (u1x, u1y, u1z), (u2x, u2y, u2z)],
        e0 + e1 + e2,
        [math.sqrt(e0), math.sqrt(e1), math.sqrt(e2)],
        (px + r * sa, py + r * ca, pz + h),
    )


def _limited_flexions(t1, t2, t3, n1, n2, n3, m11, m12, m13, m22, m23, m33, g1, g2, g3, lo, hi):
    """A finger's flexions after a step t − m⁻¹g whose result n passes a limit: the joints past theirs are held
    there and the others re-solved once (`_projected_step` written out for the finger's 3×3 system)."""
    _, lo1, lo2, lo3 = lo
    _, hi1, hi2, hi3 = hi
    held1, held2, held3 = not lo1 <= n1 <= hi1, not lo2 <= n2 <= hi2, not lo3 <= n3 <= hi3
    r1, r2, r3 = g1, g2, g3
    if held1:
        d1 = t1 - (lo1 if n1 < lo1 else hi1)  # the step that reaches the limit
        r1, r2, r3 = r1 - m11 * d1, r2 - m12 * d1, r3 - m13 * d1
    if held2:
        d2 = t2 - (lo2 if n2 < lo2 else hi2)
        r1, r2, r3 = r1 - m12 * d2, r2 - m22 * d2, r3 - m23 * d2
    if held3:
        d3 = t3 - (lo3 if n3 < lo3 else hi3)
        r1, r2, r3 = r1 - m13 * d3, r2 - m23 * d3, r3 - m33 * d3
    if held1 and held2 and held3:
        pass
    elif held2 and held3:
        d1 = r1 / m11 if m11 > 1e-30 else 0.0
    elif held1 and held3:
        d2 = r2 / m22 if m22 > 1e-30 else 0.0
    elif held1 and held2:
        d3 = r3 / m33 if m33 > 1e-30 else 0.0
    else:  # one held joint, two free ones: the 2×2 solve of `solve_spd`
        if held1:
            i, j, aii, aij, ajj, bi, bj = 2, 3, m22, m23, m33, r2, r3
        elif held2:
            i, j, aii, aij, ajj, bi, bj = 1, 3, m11, m13, m33, r1, r3
        else:
            i, j, aii, aij, ajj, bi, bj = 1, 2, m11, m12, m22, r1, r2
        det = aii * ajj - aij * aij
        if det > 1e-30:
            xi, xj = (ajj * bi - aij * bj) / det, (aii * bj - aij * bi) / det
        else:
            matrix = [[0.0] * 4, [0.0, m11, m12, m13], [0.0, m12, m22, m23], [0.0, m13, m23, m33]]
            x = solve_spd(matrix, [0.0, r1, r2, r3], [i, j])
            xi, xj = x[i], x[j]
        if held1:
            d2, d3 = xi, xj
        elif held2:
            d1, d3 = xi, xj
        else:
            d1, d2 = xi, xj
    t1, t2, t3 = t1 - d1, t2 - d2, t3 - d3
    if t1 < lo1:
        t1 = lo1
    elif t1 > hi1:
        t1 = hi1
    if t2 < lo2:
        t2 = lo2
    elif t2 > hi2:
        t2 = hi2
    if t3 < lo3:
        t3 = lo3
    elif t3 > hi3:
        t3 = hi3
    return t1, t2, t3


def fit_thumb(
    q: list[float],
    base: Point,
    p1: Point,
    p2: Point,
    p3: Point,
    lengths: Point,
    lo: list[float],
    hi: list[float],
    iterations: int,
    damping: float,
    ph: tuple[Point, Point],
) -> tuple[list[float], list[Vec], float, list[float], Vec]:
    """The thumb's [a, t1, t2, t3] [rad] fitted from `q` to its MCP, IP, tip keypoints p1…p3 (CMC `base`, palm
    frame [m]), with the fitted points, cost, distances and PH tip as `fit_finger`: Gauss–Newton steps over all
    four joints (its IP turns the tip out of the flexion plane, which couples the azimuth), within the limits."""
    a, t1, t2, t3 = q
    l1, l2, l3 = lengths
    bx, by, bz = base
    x0, y0, z0 = p1[0] - bx, p1[1] - by, p1[2] - bz
    x1, y1, z1 = p2[0] - bx, p2[1] - by, p2[2] - bz
    x2, y2, z2 = p3[0] - bx, p3[1] - by, p3[2] - bz
    lo0, lo1, lo2, lo3 = lo
    hi0, hi1, hi2, hi3 = hi
    cos, sin = math.cos, math.sin
    for _ in range(iterations):
        sa, ca = sin(a), cos(a)
        f2 = t1 + t2
        c1, s1, c2, s2, ci, si = cos(t1), sin(t1), cos(f2), sin(f2), cos(t3), sin(t3)
        e = l3 * ci
        r0, h0 = l1 * c1, l1 * s1
        r1, h1 = r0 + l2 * c2, h0 + l2 * s2
        r2, h2, side = r1 + e * c2, h1 + e * s2, l3 * si
        # residual components along u = (sin a, cos a, 0), w = (cos a, −sin a, 0) and z
        e0u, e0w, e0z = r0 - (x0 * sa + y0 * ca), -(x0 * ca - y0 * sa), h0 - z0
        e1u, e1w, e1z = r1 - (x1 * sa + y1 * ca), -(x1 * ca - y1 * sa), h1 - z1
        e2u, e2w, e2z = r2 - (x2 * sa + y2 * ca), side - (x2 * ca - y2 * sa), h2 - z2
        # Jacobian rows (u, w, z of points 0, 1, 2) × columns (a, t1, t2, t3), zeros left out
        # a: (−side_k, r_k, 0); t1: (−h_k, 0, r_k); t2 (points 1, 2): (−(h_k − h0), 0, r_k − r0);
        # t3 (tip): (−l3 sin t3 cos f2, l3 cos t3, −l3 sin t3 sin f2)
        d2u, d2z = -(h2 - h0), r2 - r0
        d1u, d1z = -(h1 - h0), r1 - r0
        pu, pw, pz = -l3 * si * c2, l3 * ci, -l3 * si * s2
        m00 = r0 * r0 + r1 * r1 + r2 * r2 + side * side + damping
        m01 = side * h2  # (−side)(−h2) on the tip's u row
        m02 = -side * d2u
        m03 = -side * pu + r2 * pw
        m11 = h0 * h0 + r0 * r0 + h1 * h1 + r1 * r1 + h2 * h2 + r2 * r2 + damping
        m12 = -h1 * d1u + r1 * d1z - h2 * d2u + r2 * d2z
        m13 = -h2 * pu + r2 * pz
        m22 = d1u * d1u + d1z * d1z + d2u * d2u + d2z * d2z + damping
        m23 = d2u * pu + d2z * pz
        m33 = pu * pu + pw * pw + pz * pz + damping
        g0 = r0 * e0w + r1 * e1w + r2 * e2w - side * e2u
        g1 = -h0 * e0u + r0 * e0z - h1 * e1u + r1 * e1z - h2 * e2u + r2 * e2z
        g2 = d1u * e1u + d1z * e1z + d2u * e2u + d2z * e2z
        g3 = pu * e2u + pw * e2w + pz * e2z
        matrix = [[m00, m01, m02, m03], [m01, m11, m12, m13], [m02, m12, m22, m23], [m03, m13, m23, m33]]
        g = [g0, g1, g2, g3]
        step = _solve4(matrix, g)
        d0, d1, d2, d3 = step
        n0, n1, n2, n3 = a - d0, t1 - d1, t2 - d2, t3 - d3
        if lo0 <= n0 <= hi0 and lo1 <= n1 <= hi1 and lo2 <= n2 <= hi2 and lo3 <= n3 <= hi3:
            a, t1, t2, t3 = n0, n1, n2, n3
        else:
            a, t1, t2, t3 = _projected_step([a, t1, t2, t3], step, matrix, g, lo, hi, 0)
    # The points (`digit_points`) and the PH's tip (`digit_tip`) at the result, on one set of sines and cosines.
    sa, ca = sin(a), cos(a)
    f2 = t1 + t2
    c1, s1, c2, s2, ci, si = cos(t1), sin(t1), cos(f2), sin(f2), cos(t3), sin(t3)
    r1, z1 = l1 * c1, l1 * s1
    r2, z2 = r1 + l2 * c2, z1 + l2 * s2
    e, side = l3 * ci, l3 * si
    r3, z3 = r2 + e * c2, z2 + e * s2
    points = [
        (bx + r1 * sa, by + r1 * ca, bz + z1),
        (bx + r2 * sa, by + r2 * ca, bz + z2),
        (bx + r3 * sa + side * ca, by + r3 * ca - side * sa, bz + z3),
    ]
    (px, py, pz), (k1, k2, k3) = ph
    r, h = k1 * c1 + k2 * c2, k1 * s1 + k2 * s2
    e, side = k3 * ci, k3 * si
    r, h = r + e * c2, h + e * s2
    tip = (px + r * sa + side * ca, py + r * ca - side * sa, pz + h)
    return ([a, t1, t2, t3], points, *_score(points, p1, p2, p3), tip)


def digit_tip(q: list[float], base: Point, lengths: Point, thumb: bool) -> Vec:
    """The digit's tip [m] at joints `q` [rad] (the last point of `digit_points`)."""
    a, t1, t2, t3 = q
    l1, l2, l3 = lengths
    bx, by, bz = base
    sa, ca = math.sin(a), math.cos(a)
    f2 = t1 + t2
    c2, s2 = math.cos(f2), math.sin(f2)
    r1, h1 = l1 * math.cos(t1) + l2 * c2, l1 * math.sin(t1) + l2 * s2
    if thumb:
        e, side = l3 * math.cos(t3), l3 * math.sin(t3)
        r2, h2 = r1 + e * c2, h1 + e * s2
        return (bx + r2 * sa + side * ca, by + r2 * ca - side * sa, bz + h2)
    f3 = f2 + t3
    r2, h2 = r1 + l3 * math.cos(f3), h1 + l3 * math.sin(f3)
    return (bx + r2 * sa, by + r2 * ca, bz + h2)

