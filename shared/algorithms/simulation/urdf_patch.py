"""What a downloaded URDF lacks for the simulator, supplied in a patched copy for PyBullet only (the user's file is
never written): small, consistent inertials for links that have none or an implausible one, and a small sphere at
the fingertip point of tip links without collision geometry.

Why: PyBullet gives a link without `<inertial>` 1 kg and a unit inertia (1 kg m²), silently once its C output is
silenced. On a finger, such a link (a fingertip on a fixed joint, say) is a heavy flywheel at the end of the chain:
the position motors, whose force is capped at the URDF's effort, barely move it. A fingertip without a collision
shape can touch nothing, so no touch is ever reported. `plan_patch` finds both; `write_patched` writes the copy
(mesh paths made absolute, as the copy lives elsewhere). A URDF that needs nothing is loaded as it is.

The supplied inertial is a solid of density DENSITY whose size is the link's own extent (its primitive collision
or visual geometry, the origins of its child joints, its fingertip point; at least MIN_EXTENT): a 4 cm phalanx gets
~16 g, a fingertip frame on a fixed joint MIN_MASS. Its centre of mass sits at the link origin and its inertia is
isotropic, m L² / 12, so every supplied link is alike and light next to the motors' efforts.
"""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

DENSITY = 1000.0  # [kg/m³] plastic-like
MIN_EXTENT, MAX_EXTENT = 0.01, 0.15  # [m]
MIN_MASS, MAX_MASS = 0.002, 0.2  # [kg] what a supplied inertial weighs at least, at most
MAX_PLAUSIBLE_MASS = 5.0  # [kg] no link of a hand weighs more
MAX_GYRATION = 0.5  # [m] sqrt(I_max / m) above this is not a hand's link (PyBullet's default: 1 m)
TIP_SPHERE_RADIUS = 0.004  # [m]


@dataclass
class UrdfPatch:
    """What the simulator supplies: link -> why (its inertial), link -> (mass [kg], extent [m]), tip links that
    get a sphere -> the sphere's centre in the link [m]."""

    inertials: dict[str, str] = field(default_factory=dict)
    supplied: dict[str, tuple[float, float]] = field(default_factory=dict)
    tip_spheres: dict[str, tuple[float, float, float]] = field(default_factory=dict)

    def __bool__(self) -> bool:
        return bool(self.inertials or self.tip_spheres)

    def warnings(self, hand: str) -> list[str]:
        out = []
        if self.inertials:
            links = ", ".join(f"{link} ({why})" for link, why in self.inertials.items())
            lo, hi = (f(m for m, _ in self.supplied.values()) * 1e3 for f in (min, max))
            grams = f"{lo:.0f} g" if round(lo) == round(hi) else f"{lo:.0f}–{hi:.0f} g"
            out.append(
                f"{hand}: {len(self.inertials)} link(s) without a plausible <inertial> get small ones in simulation "
                f"({grams}, from their size; PyBullet would give them 1 kg and 1 kg m², too heavy for the finger "
                f"motors): {links}. The URDF file is unchanged; give these links real inertials to silence this"
            )
        if self.tip_spheres:
            out.append(
                f"{hand}: fingertip link(s) without collision geometry get a {TIP_SPHERE_RADIUS * 1e3:.0f} mm sphere "
                f"at the tip point in simulation, so that touches can be reported: {', '.join(self.tip_spheres)}. "
                "The URDF file is unchanged; give these links <collision> geometry to silence this"
            )
        return out


def _floats(text: str | None, n: int = 3, default: float = 0.0) -> list[float]:
    values = [float(v) for v in (text or "").split()]
    return values if len(values) == n else [default] * n


def _attribute(element: ET.Element | None, key: str) -> str:
    """The attribute `key` of `element`; TypeError when the element or the attribute is missing."""
    value = None if element is None else element.get(key)
    if value is None:
        raise TypeError(f"no attribute {key!r}")
    return value


def inertial_problem(link: ET.Element, moving: bool = True) -> str | None:
    """Why the link's inertial is not one a hand link can have (None: it is plausible). A point mass (zero
    inertia) is plausible on a link that a fixed joint holds (`moving` False), e.g. a fingertip frame."""
    inertial = link.find("inertial")
    if inertial is None:
        return "none"
    try:
        mass = float(_attribute(inertial.find("mass"), "value"))
        el = inertial.find("inertia")
        ixx, ixy, ixz, iyy, iyz, izz = (float(_attribute(el, k)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"))
    except (TypeError, ValueError):
        return "incomplete"
    if not math.isfinite(mass) or mass <= 0:
        return f"mass {mass:g} kg"
    if mass > MAX_PLAUSIBLE_MASS:
        return f"mass {mass:g} kg"
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if not np.isfinite(tensor).all():
        return "inertia not finite"
    principal = np.linalg.eigvalsh(tensor)
    if not moving and np.abs(principal).max() <= 1e-12:
        return None  # a point mass, fixed to its parent
    if principal.min() <= 0:
        return "inertia not positive definite"
    a, b, c = principal
    if a + b < c * (1 - 1e-6):
        return "inertia violates the triangle inequality"
    if math.sqrt(c / mass) > MAX_GYRATION:
        return f"inertia {c:g} kg m² for {mass:g} kg"
    return None


def _geometry_extent(link: ET.Element) -> float:
    """The largest size of the link's primitive shapes [m] (meshes are not read: 0)."""
    extent = 0.0
    for geometry in link.findall("./collision/geometry") + link.findall("./visual/geometry"):
        if (box := geometry.find("box")) is not None:
            extent = max(extent, max(_floats(box.get("size"))))
        elif (sphere := geometry.find("sphere")) is not None:
            extent = max(extent, 2 * float(sphere.get("radius", 0)))
        elif (cyl := geometry.find("cylinder")) is not None:
            extent = max(extent, float(cyl.get("length", 0)), 2 * float(cyl.get("radius", 0)))
    return extent


def plan_patch(urdf: Path, tips: dict[str, tuple[float, float, float]], root: ET.Element | None = None) -> UrdfPatch:
    """What the URDF at `urdf` needs; `tips`: the fingertip links -> the tip point in the link [m]."""
    root = root if root is not None else ET.parse(urdf).getroot()
    # Every link is named (`read_urdf`, which a hand's model passed, checks it; "" as it reads a missing name).
    links = {link.get("name", ""): link for link in root.findall("link")}
    reach: dict[str, float] = dict.fromkeys(links, 0.0)
    moving = {
        child.get("link")
        for j in root.findall("joint")
        if j.get("type") not in ("fixed", None) and (child := j.find("child")) is not None
    }
    for joint in root.findall("joint"):
        parent = joint.find("parent")
        origin = joint.find("origin")
        parent_link = parent.get("link") if parent is not None else None
        if parent_link is not None and parent_link in reach:
            length = float(np.linalg.norm(_floats(origin.get("xyz") if origin is not None else None)))
            reach[parent_link] = max(reach[parent_link], length)
    patch = UrdfPatch()
    for name, link in links.items():
        problem = inertial_problem(link, name in moving)
        if problem is None:
            continue
        extent = max(reach[name], _geometry_extent(link), float(np.linalg.norm(tips.get(name, (0.0, 0.0, 0.0)))))
        extent = min(max(extent, MIN_EXTENT), MAX_EXTENT)
        mass = min(max(DENSITY * extent * (extent / 2) ** 2, MIN_MASS), MAX_MASS)
        patch.inertials[name] = problem
        patch.supplied[name] = (mass, extent)
    for name, point in tips.items():
        if name in links and links[name].find("collision") is None:
            patch.tip_spheres[name] = point
    return patch


def _absolute_mesh(filename: str, base: Path) -> str:
    """A mesh file name the copy (in another folder) can use: relative paths and package:// URIs resolved against
    the URDF's folder, the way PyBullet searches them."""
    if filename.startswith("file://"):
        filename = filename.removeprefix("file://")
    if filename.startswith("package://"):
        rest = filename.removeprefix("package://")
        _, _, inner = rest.partition("/")
        for candidate in (base / inner, base / rest, base.parent / rest, base.parent / inner):
            if candidate.is_file():
                return str(candidate.resolve())
        return filename
    if os.path.isabs(filename) or "://" in filename:
        return filename
    return str((base / filename).resolve())


def write_patched(urdf: Path, patch: UrdfPatch, out: Path, root: ET.Element | None = None) -> Path:
    """The URDF with `patch` applied, written to `out` (a file), mesh paths made absolute."""
    tree_root = root if root is not None else ET.parse(urdf).getroot()
    base = urdf.resolve().parent
    for mesh in tree_root.iter("mesh"):
        if filename := mesh.get("filename"):
            mesh.set("filename", _absolute_mesh(filename, base))
    links = {link.get("name", ""): link for link in tree_root.findall("link")}
    for name, (mass, extent) in patch.supplied.items():
        link = links[name]
        for old in link.findall("inertial"):
            link.remove(old)
        i = mass * extent**2 / 12
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
        ET.SubElement(inertial, "mass", value=f"{mass:.6g}")
        ET.SubElement(inertial, "inertia", ixx=f"{i:.6g}", ixy="0", ixz="0", iyy=f"{i:.6g}", iyz="0", izz=f"{i:.6g}")
    for name, point in patch.tip_spheres.items():
        collision = ET.SubElement(links[name], "collision", name=f"{name}_tip_sphere")
        ET.SubElement(collision, "origin", xyz=" ".join(f"{v:.9g}" for v in point), rpy="0 0 0")
        geometry = ET.SubElement(collision, "geometry")
        ET.SubElement(geometry, "sphere", radius=f"{TIP_SPHERE_RADIUS:g}")
    ET.ElementTree(tree_root).write(out, encoding="unicode", xml_declaration=True)
    return out
