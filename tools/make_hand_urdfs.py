"""Generate the URDFs of the built-in hands from their Denavit–Hartenberg tables.

The kinematic numbers come from `tests/data/hand_kinematics_reference.json` (SynGrasp hand files, see that file's
`source` fields); this script adds what SynGrasp does not model: fingertip and finger-base frames, masses and
inertias, collision geometry and joint couplings. Run it after changing a table or a hand's physical properties:

    python tools/make_hand_urdfs.py            # rewrites hands/<name>/hand.urdf for every built-in hand

The generated files are committed: the URDF, not this script, is the hand's definition at run time.

`paradigmatic_left` is `paradigmatic` mirrored (`MIRRORED`, `mirrored_urdf`): the same joints and limits, every
placement reflected through the root frame's y-z plane, so that the same joint angles put its tips at the right
hand's tips with x negated.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "tests" / "data" / "hand_kinematics_reference.json"
MM = 1e-3
DENSITY = 1100.0  # [kg/m^3] links are solid cylinders of this density: close to a finger, light for a robot
H_FLIP = np.diag([1.0, -1.0, -1.0, 1.0])  # DLR-HIT II: SynGrasp palm = URDF palm turned 180 deg about x


@dataclass(frozen=True)
class FingerSpec:
    name: str  # semantic finger name: thumb, index, middle, ring, little
    source: str  # key of the finger in the reference JSON
    joints: tuple[str, ...]
    limits: tuple[tuple[float, float], ...] | None = None  # [rad]; None: the reference's limits
    mimic: dict[str, tuple[str, float, float]] = field(default_factory=dict)  # joint -> (driver, mult, offset)


@dataclass(frozen=True)
class HandSpec:
    name: str
    source: str  # key of the hand in the reference JSON
    radius: float  # [m] finger link radius
    fingers: tuple[FingerSpec, ...]
    root_from_sg: np.ndarray = field(default_factory=lambda: np.eye(4))  # URDF root <- SynGrasp palm frame
    effort: float = 2.0  # [N m]
    velocity: float = 6.0  # [rad/s]
    palm_plate: bool = False  # the palm a plate through the finger bases (else the box around every base)


DEG = math.pi / 180.0
# Human-like ranges in place of SynGrasp's default [0, pi/2]: MCP ab/adduction +-25 deg, PIP up to 120 deg; the
# thumb's CMC rotation reaches -90 deg (towards the fingers), its MCP -30 deg (hyperextension) and its last
# joint +-90 deg, so that the model's short (50 mm) thumb can oppose every finger, as tip-to-tip needs.
HUMAN_FINGER = ((-25 * DEG, 25 * DEG), (0.0, 90 * DEG), (0.0, 120 * DEG), (0.0, 90 * DEG))
HUMAN_THUMB = ((-90 * DEG, 60 * DEG), (0.0, 90 * DEG), (-30 * DEG, 90 * DEG), (-90 * DEG, 90 * DEG))
UB_FINGER = ((-15 * DEG, 15 * DEG), (0.0, 90 * DEG), (0.0, 90 * DEG), (0.0, 90 * DEG))


def _finger(name: str, source: str, roles: tuple[str, ...], **kw) -> FingerSpec:
    return FingerSpec(name, source, tuple(f"{name}_{r}" for r in roles), **kw)


FINGER_ROLES = ("abd", "mcp", "pip", "dip")
THUMB_ROLES = ("cmc_rot", "cmc_flex", "mcp", "ip")

HANDS = (
    HandSpec(
        "paradigmatic",
        "paradigmatic",
        radius=8.0 * MM,
        fingers=(
            _finger("thumb", "thumb", THUMB_ROLES, limits=HUMAN_THUMB),
            *(_finger(f, f, FINGER_ROLES, limits=HUMAN_FINGER) for f in ("index", "middle", "ring", "little")),
        ),
    ),
    HandSpec(
        "three_finger",
        "barrett_like_3f",
        radius=12.0 * MM,
        effort=4.0,
        fingers=(
            _finger("thumb", "F1", ("mcp", "pip")),
            _finger("index", "F2", ("spread", "mcp", "pip")),
            _finger("middle", "F3", ("spread", "mcp", "pip")),
        ),
    ),
    HandSpec(
        "allegro",
        "allegro",
        radius=12.0 * MM,
        effort=0.7,
        fingers=(
            _finger("thumb", "thumb", ("rot", "abd", "mcp", "dip")),
            *(_finger(f, f, FINGER_ROLES) for f in ("index", "middle", "ring")),
        ),
    ),
    HandSpec(
        "dlr_hit2",
        "dlr_hit_ii",
        radius=10.0 * MM,
        root_from_sg=H_FLIP,
        palm_plate=True,
        fingers=tuple(
            _finger(f, f, FINGER_ROLES, mimic={f"{f}_dip": (f"{f}_pip", 1.0, 0.0)})
            for f in ("thumb", "index", "middle", "ring", "little")
        ),
    ),
    HandSpec(
        "ubhand4",
        "ubhand_iv",
        radius=9.0 * MM,
        palm_plate=True,
        fingers=(
            _finger("thumb", "thumb", THUMB_ROLES),
            *(_finger(f, f, FINGER_ROLES, limits=UB_FINGER) for f in ("index", "middle", "ring", "little")),
        ),
    ),
)


def rot_z(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def rot_x(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    m = np.eye(4)
    m[1:3, 1:3] = [[c, -s], [s, c]]
    return m


def translation(x: float, y: float, z: float) -> np.ndarray:
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def orthonormal(r: np.ndarray) -> np.ndarray:
    """The rotation nearest to `r` (the reference rounds its matrices to six digits)."""
    u, _, vt = np.linalg.svd(r)
    out = u @ vt
    if np.linalg.det(out) < 0:
        raise ValueError("reflection where a rotation is expected")
    return out


def rpy(r: np.ndarray) -> tuple[float, float, float]:
    """URDF fixed-axis roll, pitch, yaw of a rotation R = Rz(yaw) Ry(pitch) Rx(roll)."""
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if abs(math.cos(pitch)) < 1e-9:
        return (math.atan2(-r[1, 2], r[1, 1]), pitch, 0.0)
    return (math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0]))


def frame_to(direction: np.ndarray) -> np.ndarray:
    """A rotation whose z-axis is `direction` (for cylinders, which URDF aligns with z)."""
    z = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def origin(t: np.ndarray) -> str:
    xyz = " ".join(f"{v:.9g}" for v in t[:3, 3])
    angles = " ".join(f"{v:.9g}" for v in rpy(t[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{angles}"/>'


def inertial_cylinder(t: np.ndarray, radius: float, length: float) -> str:
    mass = max(DENSITY * math.pi * radius**2 * length, 0.005)
    i_axis = 0.5 * mass * radius**2
    i_perp = mass * (3 * radius**2 + length**2) / 12.0
    return (
        f'<inertial>{origin(t)}<mass value="{mass:.6g}"/>'
        f'<inertia ixx="{i_perp:.6g}" ixy="0" ixz="0" iyy="{i_perp:.6g}" iyz="0" izz="{i_axis:.6g}"/></inertial>'
    )


def inertial_point(mass: float = 0.002, radius: float = 0.005) -> str:
    i = 0.4 * mass * radius**2
    return (
        f'<inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="{mass:.6g}"/>'
        f'<inertia ixx="{i:.6g}" ixy="0" ixz="0" iyy="{i:.6g}" iyz="0" izz="{i:.6g}"/></inertial>'
    )


def link(name: str, body: str = "") -> str:
    return f"  <link name={quoteattr(name)}>{body}</link>"


def segment(start: np.ndarray, end: np.ndarray, radius: float) -> tuple[str, str]:
    """Inertial and collision elements of a cylinder from `start` to `end` (link coordinates) [m]."""
    vec = end - start
    length = float(np.linalg.norm(vec))
    if length < 1e-6:
        return inertial_point(), ""
    pose = np.eye(4)
    pose[:3, :3] = frame_to(vec)
    pose[:3, 3] = (start + end) / 2
    collision = (
        f'<collision>{origin(pose)}<geometry><cylinder radius="{radius:.6g}" length="{length:.6g}"/></geometry>'
        "</collision>"
    )
    return inertial_cylinder(pose, radius, length), collision


def finger_chain(spec: HandSpec, finger: FingerSpec, data: dict) -> tuple[list[str], np.ndarray]:
    """URDF elements of one finger, and its base position in the root frame [m]."""
    src = data["fingers"][finger.source]
    joint_sign = 1.0
    if src.get("base_is_reflection"):
        proper = src["proper_equivalent"]
        base_m, rows, joint_sign = proper["base"], proper["dh"], float(proper["joint_sign"])
    else:
        base_m, rows = src["base"], src["dh"]
    base = np.eye(4)
    base[:3, :3] = orthonormal(np.array(base_m["matrix"], dtype=float))
    base[:3, 3] = np.array(base_m["xyz_mm"], dtype=float) * MM
    base = spec.root_from_sg @ base
    if spec.root_from_sg is H_FLIP:  # H is a rotation (det +1): the product stays proper
        base[:3, :3] = orthonormal(base[:3, :3])
    limits = finger.limits or tuple(tuple(x) for x in src["limits_rad"])
    if len(rows) != len(finger.joints) or len(limits) != len(finger.joints):
        raise ValueError(f"{spec.name}/{finger.name}: {len(rows)} DH rows for {len(finger.joints)} joints")

    r = spec.radius
    out: list[str] = []
    # The base frame: at the first joint, with the root's orientation (its axes carry no meaning of their own).
    base_frame = np.eye(4)
    base_frame[:3, 3] = base[:3, 3]
    out.append(link(f"{finger.name}_base", inertial_point()))
    out.append(
        f'  <joint name="{finger.name}_base_fixed" type="fixed"><parent link="palm"/>'
        f'<child link="{finger.name}_base"/>{origin(base_frame)}</joint>'
    )
    parent, parent_pose = f"{finger.name}_base", base_frame
    pose = base  # frame of joint i (its z is the joint axis), in the root
    n = len(rows)
    for i, (row, joint, (lo, hi)) in enumerate(zip(rows, finger.joints, limits)):
        link_name = f"{finger.name}_link{i + 1}"
        local = np.linalg.inv(parent_pose) @ pose
        mimic = ""
        if joint in finger.mimic:
            driver, mult, off = finger.mimic[joint]
            mimic = f'<mimic joint="{driver}" multiplier="{mult:g}" offset="{off:g}"/>'
        out.append(
            f'  <joint name="{joint}" type="revolute"><parent link="{parent}"/><child link="{link_name}"/>'
            f'{origin(local)}<axis xyz="0 0 {joint_sign:g}"/>'
            f'<limit lower="{lo:.9g}" upper="{hi:.9g}" effort="{spec.effort:g}" velocity="{spec.velocity:g}"/>'
            f"{mimic}</joint>"
        )
        # Link i spans from joint i to joint i+1 (or the tip): Rz(theta0) Tz(d) Tx(a) in its own frame.
        to_next = rot_z(row["theta0"]) @ translation(0, 0, row["d"] * MM) @ translation(row["a"] * MM, 0, 0)
        end = to_next[:3, 3]
        if i == n - 1:  # the distal cylinder ends where the fingertip sphere is centred
            length = float(np.linalg.norm(end))
            end = end * max(length - r, 0.0) / length if length > 0 else end
        inertial, collision = segment(np.zeros(3), end, r)
        out.append(link(link_name, inertial + collision))
        parent, parent_pose = link_name, pose
        pose = pose @ to_next @ rot_x(row["alpha"])
    # Fingertip frame at the SynGrasp tip point: x outward along the distal link, z towards the pad (the way the
    # tip moves when the last joint flexes), y completing a right-handed frame.
    last_axis = parent_pose[:3, 2] * joint_sign
    outward = pose[:3, 3] - parent_pose[:3, 3]
    outward /= np.linalg.norm(outward)
    pad = np.cross(last_axis, outward)
    pad /= np.linalg.norm(pad)
    tip = np.eye(4)
    tip[:3, :3] = np.column_stack([outward, np.cross(pad, outward), pad])
    tip[:3, 3] = pose[:3, 3]
    local = np.linalg.inv(parent_pose) @ tip
    sphere = (
        f'<collision><origin xyz="{-r:.6g} 0 0" rpy="0 0 0"/><geometry><sphere radius="{r:.6g}"/></geometry>'
        "</collision>"
    )
    out.append(link(f"{finger.name}_tip", inertial_point() + sphere))
    out.append(
        f'  <joint name="{finger.name}_tip_fixed" type="fixed"><parent link="{parent}"/>'
        f'<child link="{finger.name}_tip"/>{origin(local)}</joint>'
    )
    return out, base[:3, 3]


def palm(bases: list[np.ndarray], radius: float, plate: list[np.ndarray] | None = None) -> str:
    """A box around the finger bases and the palm origin, its mass about that of a palm of this size. With
    `plate` (the bases of the fingers, the thumb's left out), a plate shaped like the palm instead: on the
    principal axes of the palm origin and those bases, as thick as the bases' spread off their plane plus a link
    radius either side. The box around every base is as thick as the thumb base is far from the fingers' (86 mm on
    DLR-HIT II), and fingers enter it at half flexion."""
    pose = np.eye(4)
    if plate is None:
        pts = np.vstack([np.zeros(3), *bases])
        lo, hi = pts.min(axis=0) - radius, pts.max(axis=0) + radius
        pose[:3, 3] = (lo + hi) / 2
    else:
        pts = np.vstack([np.zeros(3), *plate])
        centre = pts.mean(axis=0)
        axes = np.linalg.svd(pts - centre)[2]  # rows: principal directions, the plate's normal last
        if np.linalg.det(axes) < 0:
            axes[2] = -axes[2]
        local = (pts - centre) @ axes.T
        lo, hi = local.min(axis=0) - radius, local.max(axis=0) + radius
        pose[:3, :3] = axes.T
        pose[:3, 3] = centre + axes.T @ ((lo + hi) / 2)
    size = np.maximum(hi - lo, 2 * radius)
    mass = max(DENSITY * float(np.prod(size)) * 0.5, 0.05)
    ix, iy, iz = (mass * (size[(k + 1) % 3] ** 2 + size[(k + 2) % 3] ** 2) / 12 for k in range(3))
    dims = " ".join(f"{v:.6g}" for v in size)
    return (
        f'<inertial>{origin(pose)}<mass value="{mass:.6g}"/>'
        f'<inertia ixx="{ix:.6g}" ixy="0" ixz="0" iyy="{iy:.6g}" iyz="0" izz="{iz:.6g}"/></inertial>'
        f'<collision>{origin(pose)}<geometry><box size="{dims}"/></geometry></collision>'
    )


def urdf(spec: HandSpec, data: dict) -> str:
    chains, bases, finger_bases = [], [], []
    for finger in spec.fingers:
        elements, base = finger_chain(spec, finger, data)
        chains.extend(elements)
        bases.append(base)
        if finger.name != "thumb":
            finger_bases.append(base)
    header = (
        '<?xml version="1.0"?>\n'
        f"<!-- Generated by tools/make_hand_urdfs.py from {data['source'][0]} (see README.md). -->\n"
        f'<robot name="{spec.name}">\n'
    )
    palm_link = link("palm", palm(bases, spec.radius, finger_bases if spec.palm_plate else None))
    return header + palm_link + "\n" + "\n".join(chains) + "\n</robot>\n"


# Left hands made as a right hand's mirror image: name -> the right hand it mirrors.
MIRRORED = {"paradigmatic_left": "paradigmatic"}
_XYZ_RPY = re.compile(r'<origin xyz="([^"]*)" rpy="([^"]*)"/>')
_AXIS = re.compile(r'<axis xyz="([^"]*)"/>')


def rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """The rotation of URDF roll, pitch, yaw: Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def mirrored_urdf(text: str, name: str, right: str) -> str:
    """A right hand's generated URDF as its left twin: every frame conjugated by the reflection M = diag(-1, 1, 1)
    (a placement (R, p) becomes (M R M, M p), a joint axis a becomes -M a, since M Rot(a, q) M = Rot(-M a, q)),
    so the same joint angles give the mirror image. Conjugation turns a frame's x the wrong way (x' = -M x): the
    fingertip frames get Rz(pi) after it, to point x outward and z towards the pad again. Inertias need nothing:
    every inertia here is diagonal in its own frame, and M diag M = diag."""
    m = np.diag([-1.0, 1.0, 1.0])
    turn = rot(0.0, 0.0, math.pi)

    def placement(match: re.Match, tip: bool) -> str:
        xyz = np.array([float(v) for v in match.group(1).split()])
        r = m @ rot(*(float(v) for v in match.group(2).split())) @ m
        t = np.eye(4)
        t[:3, :3] = r @ turn if tip else r
        t[:3, 3] = m @ xyz
        return origin(t)

    def axis(match: re.Match) -> str:
        a = -m @ np.array([float(v) for v in match.group(1).split()])
        return '<axis xyz="' + " ".join(f"{v + 0.0:g}" for v in a) + '"/>'

    lines = []
    for line in text.splitlines():
        tip = '_tip_fixed"' in line
        line = _XYZ_RPY.sub(lambda mt, tip=tip: placement(mt, tip), line)
        lines.append(_AXIS.sub(axis, line))
    out = "\n".join(lines) + "\n"
    out = out.replace(f'<robot name="{right}">', f'<robot name="{name}">')
    return out.replace("(see README.md). -->", f"(see README.md), {right} mirrored (x -> -x). -->")


def main() -> None:
    reference = json.loads(REFERENCE.read_text())
    for spec in HANDS:
        out = ROOT / "hands" / spec.name / "hand.urdf"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(urdf(spec, reference[spec.source]))
        print(f"wrote {out.relative_to(ROOT)}")
    for name, right in MIRRORED.items():
        out = ROOT / "hands" / name / "hand.urdf"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(mirrored_urdf((ROOT / "hands" / right / "hand.urdf").read_text(), name, right))
        print(f"wrote {out.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
