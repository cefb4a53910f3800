"""A URDF as a tree of links with their geometry and inertials: what `hands init` reads to propose a hand folder
and `hands check` reads to judge one, beyond the joints and limits that `urdf.read_urdf` checks.

Errors name the file and the element: a link that is the child of two joints (a loop), a mesh file that is not
there, a `package://` path that cannot be resolved without ROS.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.core.errors import HandFileError, UrdfError
from shared.models.hands.urdf import UrdfInfo, UrdfJoint, read_urdf


@dataclass(frozen=True)
class Geometry:
    kind: str  # "box", "cylinder", "sphere" or "mesh"
    origin: np.ndarray  # (4, 4) placement in the link's frame
    size: tuple[float, ...]  # box (x, y, z), cylinder (radius, length), sphere (radius) [m]; mesh: scale (3,)
    mesh: str = ""  # the filename attribute as written
    mesh_path: Path | None = None  # resolved file, for meshes


@dataclass(frozen=True)
class Inertial:
    mass: float  # [kg]
    moments: np.ndarray  # (3,) principal moments [kg m^2], ascending


@dataclass(frozen=True)
class LinkInfo:
    name: str
    inertial: Inertial | None
    collisions: tuple[Geometry, ...]
    visuals: tuple[Geometry, ...]


@dataclass(frozen=True)
class UrdfTree:
    info: UrdfInfo
    links: dict[str, LinkInfo]
    parent_joint: dict[str, UrdfJoint]  # link -> the joint it hangs on (none for the root)
    child_joints: dict[str, tuple[UrdfJoint, ...]]  # link -> the joints hanging on it, in URDF order

    @property
    def path(self) -> Path:
        return self.info.path

    def meshes(self) -> list[Geometry]:
        return [g for link in self.links.values() for g in (*link.collisions, *link.visuals) if g.kind == "mesh"]

    def missing_meshes(self) -> list[str]:
        return sorted({g.mesh for g in self.meshes() if g.mesh_path is None or not g.mesh_path.is_file()})

    def fixed_subtree(self, link: str) -> list[str]:
        """`link` and every link hanging below it on fixed joints only (they move with it)."""
        out, todo = [], [link]
        while todo:
            name = todo.pop(0)
            out.append(name)
            todo += [j.child for j in self.child_joints.get(name, ()) if j.type == "fixed"]
        return out

    def moving_links(self) -> list[str]:
        """Every link below at least one revolute joint."""
        out, todo = [], [j.child for j in self.info.movable]
        while todo:
            name = todo.pop(0)
            if name not in out:
                out.append(name)
                todo += [j.child for j in self.child_joints.get(name, ())]
        return out


def _rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _numbers(raw: str | None, n: int, default: float, where: str) -> np.ndarray:
    if raw is None:
        return np.full(n, default)
    try:
        values = np.array([float(v) for v in raw.split()])
    except ValueError:
        raise UrdfError(f"{where}: {raw!r} is not {n} numbers") from None
    if values.size == 1 and n == 3:
        values = np.repeat(values, 3)
    if values.size != n or not np.all(np.isfinite(values)):
        raise UrdfError(f"{where}: {raw!r} is not {n} finite numbers")
    return values


def _origin(elem: ET.Element, where: str) -> np.ndarray:
    h = np.eye(4)
    origin = elem.find("origin")
    if origin is not None:
        h[:3, :3] = _rpy_matrix(_numbers(origin.get("rpy"), 3, 0.0, where))
        h[:3, 3] = _numbers(origin.get("xyz"), 3, 0.0, where)
    return h


def _geometry(elem: ET.Element, folder: Path, where: str) -> Geometry | None:
    geom = elem.find("geometry")
    if geom is None or len(geom) == 0:
        return None
    shape = geom[0]
    origin = _origin(elem, where)
    if shape.tag == "box":
        return Geometry("box", origin, tuple(_numbers(shape.get("size"), 3, 0.0, where)))
    if shape.tag == "cylinder":
        return Geometry("cylinder", origin, (float(shape.get("radius", 0)), float(shape.get("length", 0))))
    if shape.tag == "sphere":
        return Geometry("sphere", origin, (float(shape.get("radius", 0)),))
    if shape.tag == "mesh":
        name = shape.get("filename", "")
        if name.startswith("package://"):
            raise UrdfError(
                f"{where}: mesh {name!r} is a ROS package:// path, which handmap cannot resolve; "
                "make it relative to the URDF's folder"
            )
        path = Path(name.removeprefix("file://"))
        path = path if path.is_absolute() else folder / path
        return Geometry("mesh", origin, tuple(_numbers(shape.get("scale"), 3, 1.0, where)), name, path)
    raise UrdfError(f"{where}: unknown geometry <{shape.tag}>")


def _inertial(elem: ET.Element, where: str) -> Inertial | None:
    inertial = elem.find("inertial")
    if inertial is None:
        return None
    mass_elem, inertia = inertial.find("mass"), inertial.find("inertia")
    mass = float(mass_elem.get("value", "nan")) if mass_elem is not None else float("nan")
    if inertia is None:
        return Inertial(mass, np.zeros(3))
    try:
        v = {k: float(inertia.get(k, 0.0)) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    except ValueError:
        raise UrdfError(f"{where}: <inertia> attributes must be numbers") from None
    tensor = np.array([[v["ixx"], v["ixy"], v["ixz"]], [v["ixy"], v["iyy"], v["iyz"]], [v["ixz"], v["iyz"], v["izz"]]])
    return Inertial(mass, np.linalg.eigvalsh(tensor))


def read_tree(path: Path) -> UrdfTree:
    """Parse `path` (checked by `read_urdf` first) into its link tree; `UrdfError` on a loop or bad geometry."""
    info = read_urdf(path)
    try:
        root = ET.parse(path).getroot()
    except OSError as exc:  # read_urdf has just read it; a race at most
        raise HandFileError(f"{path}: cannot read ({exc.strerror})") from None
    parent_joint: dict[str, UrdfJoint] = {}
    child_joints: dict[str, list[UrdfJoint]] = {}
    for j in info.joints:
        if j.child in parent_joint:
            raise UrdfError(
                f"{path}: link {j.child!r} is the child of joints {parent_joint[j.child].name!r} and {j.name!r}: "
                "a loop (a URDF must be a tree)"
            )
        if j.child == j.parent:
            raise UrdfError(f"{path}: joint {j.name!r} connects link {j.child!r} to itself: a loop")
        parent_joint[j.child] = j
        child_joints.setdefault(j.parent, []).append(j)
    seen, todo = set(), [info.root_link]
    while todo:
        name = todo.pop()
        seen.add(name)
        todo += [j.child for j in child_joints.get(name, ())]
    if unreached := [link for link in info.links if link not in seen]:
        raise UrdfError(f"{path}: link(s) {unreached} cannot be reached from the root {info.root_link!r}: a loop")
    links = {}
    for elem in root.findall("link"):
        name = elem.get("name", "")
        where = f"{path}: link {name!r}"
        links[name] = LinkInfo(
            name,
            _inertial(elem, where),
            tuple(g for c in elem.findall("collision") if (g := _geometry(c, path.parent, where))),
            tuple(g for c in elem.findall("visual") if (g := _geometry(c, path.parent, where))),
        )
    return UrdfTree(info, links, parent_joint, {k: tuple(v) for k, v in child_joints.items()})


def geometry_points(geom: Geometry) -> np.ndarray:
    """(P, 3) [m] points on a geometry (box corners, cylinder rims, sphere extremes, mesh vertices) in the link's
    frame; an empty array for a mesh format it cannot read (OBJ and binary STL are read)."""
    if geom.kind == "box":
        half = np.array(geom.size) / 2
        local = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    elif geom.kind == "cylinder":
        r, length = geom.size
        a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        rim = np.column_stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)])
        half = np.array([0.0, 0.0, length / 2])
        local = np.vstack([rim + half, rim - half])
    elif geom.kind == "sphere":
        r = geom.size[0]
        local = np.vstack([np.eye(3) * r, -np.eye(3) * r])
    else:
        local = _mesh_vertices(geom.mesh_path) * np.array(geom.size)
    if local.size == 0:
        return np.zeros((0, 3))
    return local @ geom.origin[:3, :3].T + geom.origin[:3, 3]


def _mesh_vertices(path: Path | None) -> np.ndarray:
    if path is None or not path.is_file():
        return np.zeros((0, 3))
    suffix = path.suffix.lower()
    if suffix == ".obj":
        rows = [line.split()[1:4] for line in path.read_text(errors="replace").splitlines() if line.startswith("v ")]
        return np.array(rows, dtype=float).reshape(-1, 3)
    if suffix == ".stl":
        data = path.read_bytes()
        if data[:5] != b"solid" and len(data) > 84:
            n = int.from_bytes(data[80:84], "little")
            dtype = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
            faces = np.frombuffer(data, dtype=dtype, count=n, offset=84)
            return faces["v"].reshape(-1, 3).astype(float)
    return np.zeros((0, 3))
