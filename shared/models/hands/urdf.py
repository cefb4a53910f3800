"""What handmap needs to know of a URDF before Pinocchio or PyBullet see it: joints, limits, couplings, links.

Parsing it ourselves gives errors that name the file, the element and the problem, where the C++ parsers behind
Pinocchio and PyBullet print to stderr and fail vaguely.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from shared.core.errors import HandFileError, UrdfError


@dataclass(frozen=True)
class Mimic:
    """A coupled joint: q = multiplier * q[driver] + offset [rad]."""

    driver: str
    multiplier: float
    offset: float


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    type: str  # "revolute" or "fixed": a hand's joints turn, and every command must have limits to respect
    parent: str
    child: str
    lower: float  # [rad]
    upper: float  # [rad]
    effort: float  # [N m]
    velocity: float  # [rad/s]
    mimic: Mimic | None
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)  # unit rotation axis in the joint frame (URDF default x)


@dataclass(frozen=True)
class UrdfInfo:
    path: Path
    robot_name: str
    links: tuple[str, ...]
    joints: tuple[UrdfJoint, ...]
    root_link: str

    @property
    def movable(self) -> tuple[UrdfJoint, ...]:
        return tuple(j for j in self.joints if j.type != "fixed")

    def joint(self, name: str) -> UrdfJoint:
        for j in self.joints:
            if j.name == name:
                return j
        raise KeyError(name)


def _float(elem: ET.Element, attr: str, default: float | None, where: str) -> float:
    raw = elem.get(attr)
    if raw is None:
        if default is None:
            raise UrdfError(f"{where}: missing attribute {attr!r}")
        return default
    try:
        value = float(raw)
    except ValueError:
        raise UrdfError(f"{where}: attribute {attr}={raw!r} is not a number") from None
    if not math.isfinite(value):
        raise UrdfError(f"{where}: attribute {attr}={raw!r} is not finite")
    return value


def _axis(joint: ET.Element, where: str) -> tuple[float, float, float]:
    """The joint's <axis xyz>, normalized (as Pinocchio and PyBullet normalize it); x where it is absent."""
    elem = joint.find("axis")
    raw = "1 0 0" if elem is None else elem.get("xyz", "1 0 0")
    try:
        xyz = [float(v) for v in raw.split()]
    except ValueError:
        raise UrdfError(f"{where}: <axis xyz={raw!r}> is not three numbers") from None
    norm = math.sqrt(sum(v * v for v in xyz)) if len(xyz) == 3 and all(map(math.isfinite, xyz)) else 0.0
    if norm < 1e-9:
        raise UrdfError(f"{where}: <axis xyz={raw!r}> must be three finite numbers, not all zero")
    return (xyz[0] / norm, xyz[1] / norm, xyz[2] / norm)


def read_urdf(path: Path) -> UrdfInfo:
    """Parse and check a URDF; raise `HandFileError` or `UrdfError` naming what is wrong."""
    path = Path(path)
    if not path.is_file():
        raise HandFileError(f"URDF not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise UrdfError(f"{path}: not well-formed XML ({exc})") from None
    except OSError as exc:
        raise HandFileError(f"{path}: cannot read ({exc.strerror})") from None
    if root.tag != "robot":
        raise UrdfError(f"{path}: root element is <{root.tag}>, expected <robot>")
    links = tuple(link.get("name", "") for link in root.findall("link"))
    if not links or "" in links:
        raise UrdfError(f"{path}: every <link> needs a name, and there must be at least one")
    if len(set(links)) != len(links):
        raise UrdfError(f"{path}: duplicate link names")
    joints = []
    for elem in root.findall("joint"):
        name = elem.get("name")
        where = f"{path}: joint {name!r}"
        jtype = elem.get("type")
        parent, child = elem.find("parent"), elem.find("child")
        if not name or not jtype or parent is None or child is None:
            raise UrdfError(f"{where}: needs a name, a type, a <parent> and a <child>")
        parent_link, child_link = parent.get("link", ""), child.get("link", "")
        for link in (parent_link, child_link):
            if link not in links:
                raise UrdfError(f"{where}: refers to link {link!r}, which the URDF does not define")
        lower = upper = 0.0
        effort = velocity = 0.0
        if jtype == "revolute":
            limit = elem.find("limit")
            if limit is None:
                raise UrdfError(f"{where}: a {jtype} joint needs a <limit>")
            lower = _float(limit, "lower", 0.0, where)
            upper = _float(limit, "upper", 0.0, where)
            effort = _float(limit, "effort", None, where)
            velocity = _float(limit, "velocity", None, where)
            if not lower < upper:
                raise UrdfError(f"{where}: limit lower={lower} must be below upper={upper}")
        elif jtype != "fixed":
            raise UrdfError(f"{where}: joint type {jtype!r} is not supported (revolute with limits, or fixed)")
        mimic = None
        if (m := elem.find("mimic")) is not None:
            mimic = Mimic(m.get("joint", ""), _float(m, "multiplier", 1.0, where), _float(m, "offset", 0.0, where))
        axis = _axis(elem, where)
        joints.append(UrdfJoint(name, jtype, parent_link, child_link, lower, upper, effort, velocity, mimic, axis))
    names = [j.name for j in joints]
    if len(set(names)) != len(names):
        raise UrdfError(f"{path}: duplicate joint names")
    for j in joints:
        if j.mimic and j.mimic.driver not in names:
            raise UrdfError(f"{path}: joint {j.name!r} mimics {j.mimic.driver!r}, which the URDF does not define")
    children = {j.child for j in joints}
    roots = [link for link in links if link not in children]
    if len(roots) != 1:
        raise UrdfError(f"{path}: expected one root link, found {roots or 'none'}")
    return UrdfInfo(path, root.get("name", ""), links, tuple(joints), roots[0])
