"""The fit's per-digit closed forms in plain floats: the start angles from bone directions, and the points.

Same kinematics as `chains` (which documents them and is tested against Pinocchio), written out per digit in
Python floats: each digit's start is a few dozen float operations, and on this project's machines a numpy call
costs about as much as fifty of them. (The Gauss–Newton step itself stays vectorized over the five digits in
`fit.refine`: written out per digit in floats it measured slower.)
"""

from __future__ import annotations

import math

AXIS_WEIGHT = 1 / 0.03  # [1/m] weight of the flexion axis against the first bone in a digit's azimuth
UNDEFINED2 = 0.005**2  # [m²] below this the azimuth is undefined: the previous frame's is kept

Vec = tuple[float, float, float]


def start_angles(base: Vec, p1: Vec, p2: Vec, p3: Vec, thumb: bool, previous_azimuth: float) -> list[float]:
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


def digit_points(q: list[float], base: Vec, lengths: Vec, thumb: bool) -> list[Vec]:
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
