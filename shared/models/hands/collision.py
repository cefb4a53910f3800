"""A hand's collision model: its URDF collision shapes as capsules and boxes, and the pairs of links to keep apart.

What a command must respect on a real hand is that no finger goes through another or through the palm. The model
holds each collision shape as a primitive the compiled kernels measure exactly and fast (`collision_kernel`):

- spheres and cylinders: capsules of the same radius (a cylinder's capsule is its axis swept by a sphere: it
  contains the cylinder and rounds its ends, r beyond each);
- boxes on the palm (the links no finger moves): boxes; boxes on a finger: the smallest capsule around their
  corners (kernels measure box–capsule, never box–box, and only fingers meet the palm);
- meshes: the smallest capsule around their vertices (on the palm, the oriented bounding box instead where its
  volume is smaller: palms are flat).

Every primitive contains its source geometry (`CollisionShape.outside` 0: no vertex outside) and is larger by
`CollisionShape.volume_ratio`; so a command that keeps the primitives apart keeps the URDF's shapes apart too. A
primitive inside another of its link is left out (the Shadow hand's spheres at the ends of its middle phalanges'
cylinders, whose capsules hold them): the other measures every pair it would, no farther.

Pairs checked: links of different fingers, and a finger's links against the palm's, except neighbours in the
kinematic tree (a link and the nearest link above it that has collision geometry: they touch at their joint) and
links that move as one body. The thumb's and a finger's distal links (those on the last joint) are a pinch's pair:
the mapper drops it where the finger is meant to meet the thumb. A pair closer than `ZERO_POSE_CONTACT` at the
zero pose is a model's overlap, not a command's: it is left out, with one warning for the hand. So is a pair two
links apart (one link between them, a neighbour of both) that one of the joints between them brings that close
within its range, the rest of the hand at the zero pose: the two move relative to each other only by that
link's joints, the mechanism is built for their range, and the primitives, larger than the parts, lack the
clearance it has (the Shadow hand's little knuckle against the palm, −0.3 mm at half of the metacarpal joint
LFJ5's range, 3.8 mm apart on the URDF's shapes: kept, it is a wall no correction crosses, and the little finger
never cups towards the thumb). Among the built-in hands the rule leaves out dlr_hit2's palm–thumb_link3 (thumb_mcp,
−8.8 mm) and ubhand4's palm–thumb_link2 (thumb_cmc_flex, −4.0 mm), thumb links whose URDF shapes themselves meet
the palm within that joint's range (−5.8 and −2.9 mm).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import pinocchio as pin

from shared.models.hands import collision_kernel, tree_kernel
from shared.models.hands.collision_kernel import BOX, CAPSULE
from shared.models.hands.tree import KinematicTree, kinematic_tree
from shared.models.hands.urdf_tree import Geometry, geometry_points, read_tree

if TYPE_CHECKING:
    from shared.models.hands.kinematics import HandKinematics

log = logging.getLogger(__name__)

ZERO_POSE_CONTACT = 1e-3  # [m] a pair closer than this at the zero pose is left out (the default margin)
SWEEP_SAMPLES = 33  # [-] values of a joint's range a pair two links apart is measured at (see the docstring)
_warned: set[tuple[str, tuple]] = set()  # (URDF, what was said): a process says each once, however many mappers
CAPSULE_RADII = (1.0, 1.05, 1.1, 1.2, 1.35, 1.5, 1.75, 2.0)  # × the largest distance off the axis: tried for a fit


@dataclass(frozen=True)
class CollisionShape:
    """One primitive, in the frame of the Pinocchio joint its link moves with."""

    link: str
    finger: str | None  # the finger whose joints move the link; None: the palm
    kind: int  # collision_kernel.CAPSULE or BOX
    joint: int  # Pinocchio joint id
    ends: np.ndarray  # (2, 3) [m] a capsule's axis ends; a box's centre (twice)
    radius: float  # [m] a capsule's; 0 for a box
    rotation: np.ndarray  # (3, 3) a box's axes (identity for a capsule)
    half: np.ndarray  # (3,) [m] a box's half extents (0 for a capsule)
    source: str  # the URDF geometry it stands for: "sphere", "cylinder", "box", "mesh <file>"
    outside: float  # [m] the largest distance of a source point outside the primitive (0: it contains them)
    volume_ratio: float  # [-] the primitive's volume over the source's (a mesh's: its vertices' convex hull)

    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """(centre (3,) [m] joint frame, radius [m]) of a sphere around the primitive, for the broad phase."""
        centre = self.ends.mean(axis=0)
        if self.kind == BOX:
            return centre, float(np.linalg.norm(self.half))
        return centre, float(np.linalg.norm(self.ends[1] - self.ends[0]) / 2 + self.radius)


class CollisionArrays(NamedTuple):
    """The model as the kernels take it (`*arrays`), shapes S and pairs P."""

    kind: np.ndarray  # (S,) int64
    joint: np.ndarray  # (S,) int64
    seg: np.ndarray  # (S, 2, 3) [m]
    radius: np.ndarray  # (S,) [m]
    rot: np.ndarray  # (S, 3, 3)
    half: np.ndarray  # (S, 3) [m]
    bound_c: np.ndarray  # (S, 3) [m]
    bound_r: np.ndarray  # (S,) [m]
    pairs: np.ndarray  # (P, 2) int64 shape indices, a box first
    pair_pinch: np.ndarray  # (P,) int64 the finger (hand order) whose pinch drops the pair, −1: never dropped


@dataclass(frozen=True)
class CollisionModel:
    hand: str
    shapes: tuple[CollisionShape, ...]
    link_pairs: tuple[tuple[str, str, int], ...]  # (link a, link b, pinch finger or −1) checked
    excluded: tuple[tuple[str, str, float], ...]  # (link a, link b, distance [m] at the zero pose) left out
    unread: tuple[str, ...]  # mesh files that could not be read: their links are not in the model
    arrays: CollisionArrays
    contained: int = 0  # primitives left out because another of their link contains them
    # (link a, link b, the joint, the least distance [m] it gives) left out: two links apart, one joint between
    # them brings them into contact within its range
    excluded_by_joint: tuple[tuple[str, str, str, float], ...] = ()

    def describe(self) -> dict:
        """What the model is made of, for `hands check` and the logs."""
        meshes = [s for s in self.shapes if s.source.startswith("mesh")]
        return {
            "shapes": len(self.shapes),
            "capsules": sum(s.kind == CAPSULE for s in self.shapes),
            "boxes": sum(s.kind == BOX for s in self.shapes),
            "pairs": len(self.link_pairs),
            "pinch_pairs": sum(p[2] >= 0 for p in self.link_pairs),
            "excluded_at_zero_pose": [f"{a}–{b} ({d * 1e3:.1f} mm)" for a, b, d in self.excluded],
            "excluded_by_joint": [f"{a}–{b} ({j}: {d * 1e3:.1f} mm)" for a, b, j, d in self.excluded_by_joint],
            "contained_left_out": self.contained,
            "meshes_fitted": len(meshes),
            "mesh_volume_ratio_max": max((s.volume_ratio for s in meshes), default=None),
            "outside_mm_max": max((s.outside for s in self.shapes), default=0.0) * 1e3,
            "unread_meshes": list(self.unread),
            "links": self.links(),
        }

    def links(self) -> dict[str, list[dict]]:
        """Per link, each primitive: what it is, what it stands for and how well it fits (`volume_ratio` its volume
        over the source's, `outside_mm` how far a source point lies outside it: 0, it contains them)."""
        out: dict[str, list[dict]] = {}
        for s in self.shapes:
            length = float(np.linalg.norm(s.ends[1] - s.ends[0]))
            size = (
                {"radius_mm": round(s.radius * 1e3, 3), "length_mm": round(length * 1e3, 3)}
                if s.kind == CAPSULE
                else {"size_mm": [round(float(v) * 2e3, 3) for v in s.half]}
            )
            out.setdefault(s.link, []).append(
                {
                    "primitive": "capsule" if s.kind == CAPSULE else "box",
                    **size,
                    "source": s.source,
                    "volume_ratio": round(s.volume_ratio, 3) if np.isfinite(s.volume_ratio) else None,
                    "outside_mm": round(s.outside * 1e3, 4),
                }
            )
        return out


def _capsule_fit(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The smallest-volume capsule containing `points` (N, 3) with its axis along one of their principal
    directions (each tried: a mesh's vertices are dense where it is curved, which can tilt the first one):
    (ends (2, 3), radius) [m]. For each candidate radius the ends are the tightest that still cover every point."""
    centre = points.mean(axis=0)
    rel = points - centre
    axes = np.linalg.svd(rel, full_matrices=False)[2] if len(points) > 2 else np.eye(3)
    best: tuple[float, np.ndarray, float] | None = None
    for axis in axes:
        t = rel @ axis
        rho = np.linalg.norm(rel - np.outer(t, axis), axis=1)
        rho_max = max(float(rho.max()), 1e-6)
        for scale in CAPSULE_RADII:
            r = rho_max * scale
            reach = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
            t0, t1 = float((t + reach).min()), float((t - reach).max())
            if t1 < t0:  # a sphere covers them: its centre on the axis, its radius what reaches the farthest
                mid = (t0 + t1) / 2
                t0 = t1 = mid
                r = float(np.linalg.norm(rel - mid * axis, axis=1).max())
            volume = np.pi * r * r * (t1 - t0) + 4 / 3 * np.pi * r**3
            if best is None or volume < best[0]:
                best = (volume, np.array([centre + t0 * axis, centre + t1 * axis]), r)
    assert best is not None
    return best[1], best[2]


def _box_fit(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The oriented bounding box of `points` (N, 3) on their principal axes: (centre, rotation, half extents)."""
    centre = points.mean(axis=0)
    axes = np.linalg.svd(points - centre, full_matrices=False)[2]
    if np.linalg.det(axes) < 0:
        axes[2] = -axes[2]
    local = (points - centre) @ axes.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    return centre + ((lo + hi) / 2) @ axes, axes.T.copy(), (hi - lo) / 2


def _hull_volume(points: np.ndarray) -> float:
    from scipy.spatial import ConvexHull, QhullError

    try:
        return float(ConvexHull(points).volume)
    except (QhullError, ValueError):
        return float("nan")


def _outside_capsule(points: np.ndarray, ends: np.ndarray, radius: float) -> float:
    d = ends[1] - ends[0]
    length2 = float(d @ d)
    t = np.clip((points - ends[0]) @ d / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(points))
    off = np.linalg.norm(points - (ends[0] + np.outer(t, d)), axis=1) - radius
    return max(float(off.max()), 0.0)


def _primitive(geom: Geometry, on_palm: bool, placement: np.ndarray) -> tuple | None:
    """(kind, ends, radius, rotation, half, source, outside, volume ratio) of one URDF geometry, in the joint
    frame (`placement` the link's (4, 4) in it); None for a mesh that cannot be read."""
    h = placement @ geom.origin
    rot, pos = h[:3, :3], h[:3, 3]
    eye, zero = np.eye(3), np.zeros(3)
    if geom.kind == "sphere":
        r = float(geom.size[0])
        return CAPSULE, np.array([pos, pos]), r, eye, zero, "sphere", 0.0, 1.0
    if geom.kind == "cylinder":
        r, length = float(geom.size[0]), float(geom.size[1])
        axis = rot[:, 2] * length / 2
        ratio = (length + 4 / 3 * r) / length if length > 0 else float("inf")
        return CAPSULE, np.array([pos - axis, pos + axis]), r, eye, zero, "cylinder", 0.0, ratio
    if geom.kind == "box" and on_palm:
        return BOX, np.array([pos, pos]), 0.0, rot.copy(), np.array(geom.size) / 2, "box", 0.0, 1.0
    link_points = geometry_points(geom)  # in the link's frame
    if len(link_points) == 0:
        return None
    points = link_points @ placement[:3, :3].T + placement[:3, 3]
    source = "box" if geom.kind == "box" else f"mesh {geom.mesh}"
    source_volume = float(np.prod(geom.size)) if geom.kind == "box" else _hull_volume(points)
    ends, r = _capsule_fit(points)
    capsule_volume = np.pi * r * r * float(np.linalg.norm(ends[1] - ends[0])) + 4 / 3 * np.pi * r**3
    if on_palm:  # a mesh on the palm: its bounding box where that is tighter
        centre, axes, half = _box_fit(points)
        box_volume = float(np.prod(2 * half))
        if box_volume < capsule_volume:
            return BOX, np.array([centre, centre]), 0.0, axes, half, source, 0.0, box_volume / source_volume
    outside = _outside_capsule(points, ends, r)
    return CAPSULE, ends, r, eye, zero, source, outside, capsule_volume / source_volume


def _finger_of_links(hand: HandKinematics, children: dict[str, list[str]]) -> dict[str, str]:
    """link -> the finger whose first joint it hangs below."""
    out: dict[str, str] = {}
    for f in hand.config.fingers:
        todo = [hand.urdf.joint(f.joints[0]).child]
        while todo:
            link = todo.pop()
            out[link] = f.name
            todo += children.get(link, [])
    return out


def build_collision_model(hand: HandKinematics) -> CollisionModel:
    """The collision model of `hand` from its URDF's collision shapes (see the module's docstring)."""
    tree = read_tree(hand.config.urdf)
    children: dict[str, list[str]] = {}
    for j in tree.info.joints:
        children.setdefault(j.parent, []).append(j.child)
    finger_of = _finger_of_links(hand, children)
    model = hand.model
    kin = kinematic_tree(hand)
    tip_joint = {f: int(kin.tips.joint[i]) for i, f in enumerate(hand.fingers)}

    shapes: list[CollisionShape] = []
    unread: list[str] = []
    link_joint: dict[str, int] = {}
    for name, link in tree.links.items():
        if not link.collisions:
            continue
        frame = model.frames[model.getFrameId(name, pin.FrameType.BODY)]
        link_joint[name] = int(frame.parentJoint)
        finger = finger_of.get(name)
        for geom in link.collisions:
            prim = _primitive(geom, finger is None, frame.placement.homogeneous)
            if prim is None:
                unread.append(geom.mesh)
                continue
            kind, ends, radius, rotation, half, source, outside, ratio = prim
            shapes.append(CollisionShape(name, finger, kind, int(frame.parentJoint), ends, radius, rotation, half,
                                         source, outside, ratio))  # fmt: skip
    if unread and _first_time(tree.path, ("unread", *sorted(set(unread)))):
        log.warning("%s: collision mesh(es) %s cannot be read (OBJ and binary STL are): not in its collision model",
                    hand.name, sorted(set(unread)))  # fmt: skip
    shapes, contained = _without_contained(shapes)
    has_shapes = {s.link for s in shapes}

    def geometric_parent(link: str) -> str | None:
        joint = tree.parent_joint.get(link)
        while joint is not None:
            if joint.parent in has_shapes:
                return joint.parent
            joint = tree.parent_joint.get(joint.parent)
        return None

    parent_of = {link: geometric_parent(link) for link in has_shapes}
    links = [name for name in tree.links if name in has_shapes]  # URDF order: pairs come out the same every load
    candidate: list[tuple[str, str, int]] = []
    thumb = "thumb" if "thumb" in hand.fingers else None
    for i, a in enumerate(links):
        for b in links[i + 1 :]:
            fa, fb = finger_of.get(a), finger_of.get(b)
            if fa == fb or link_joint[a] == link_joint[b] or parent_of[a] == b or parent_of[b] == a:
                continue
            pinch = -1
            if thumb in (fa, fb) and fa is not None and fb is not None:
                other = fb if fa == thumb else fa
                if link_joint[a] == tip_joint[fa] and link_joint[b] == tip_joint[fb]:
                    pinch = hand.fingers.index(other)
            candidate.append((a, b, pinch))

    index = {id(s): n for n, s in enumerate(shapes)}
    by_link: dict[str, list[CollisionShape]] = {}
    for s in shapes:
        by_link.setdefault(s.link, []).append(s)
    arrays = _arrays(shapes, [], [])
    o_rot, o_pos = np.empty((len(kin.joints.parent), 3, 3)), np.empty((len(kin.joints.parent), 3))
    tree_kernel.forward(*kin.joints, np.ascontiguousarray(hand.neutral(), dtype=float), o_rot, o_pos)
    pairs: list[tuple[int, int]] = []
    pinch_of: list[int] = []
    kept: list[tuple[str, str, int]] = []
    excluded: list[tuple[str, str, float]] = []
    by_joint: list[tuple[str, str, str, float]] = []
    for a, b, pinch in candidate:
        shape_pairs = []
        for sa in by_link[a]:
            for sb in by_link[b]:
                ia, ib = index[id(sa)], index[id(sb)]
                shape_pairs.append((ib, ia) if sb.kind == BOX else (ia, ib))
        rows = np.array(shape_pairs, dtype=np.int64).reshape(-1, 2)
        dist = np.empty(len(rows))
        collision_kernel.pair_distances(*arrays[:6], rows, o_rot, o_pos, dist)
        if dist.min() < ZERO_POSE_CONTACT:
            excluded.append((a, b, float(dist.min())))
            continue
        if parent_of.get(parent_of[a] or "") == b or parent_of.get(parent_of[b] or "") == a:
            joint_name, swept = _closest_by_one_joint(hand, kin, arrays, rows, link_joint[a], link_joint[b])
            if swept < ZERO_POSE_CONTACT:
                by_joint.append((a, b, joint_name, swept))
                continue
        kept.append((a, b, pinch))
        pairs += shape_pairs
        pinch_of += [pinch] * len(shape_pairs)
    if excluded and _first_time(tree.path, tuple(excluded)):
        log.warning(
            "%s: link pair(s) %s touch at the zero pose in the collision model: left out of it (the model's overlap, "
            "which no command can clear)",
            hand.name,
            ", ".join(f"{a}–{b} ({d * 1e3:.1f} mm)" for a, b, d in excluded),
        )
    if by_joint and _first_time(tree.path, ("by_joint", *by_joint)):
        log.warning(
            "%s: link pair(s) %s, two links apart, come into contact by one joint between them within its range in "
            "the collision model: left out of it (the mechanism's clearance, which the primitives lack)",
            hand.name,
            ", ".join(f"{a}–{b} ({j}: {d * 1e3:.1f} mm)" for a, b, j, d in by_joint),
        )
    return CollisionModel(hand.name, tuple(shapes), tuple(kept), tuple(excluded), tuple(unread),
                          _arrays(shapes, pairs, pinch_of), contained, tuple(by_joint))  # fmt: skip


def _closest_by_one_joint(
    hand: HandKinematics, kin: KinematicTree, arrays: CollisionArrays, rows: np.ndarray, joint_a: int, joint_b: int
) -> tuple[str, float]:
    """(the joint, the least distance [m]) of the shape pairs `rows` as each actuated joint on the tree's path
    between the joints joint_a and joint_b (their links' parent joints) moves alone over SWEEP_SAMPLES values of
    its range, the rest of the hand at the zero pose."""
    parent, source = kin.joints.parent, kin.joints.source
    between: list[int] = []  # the actuated joints (q indices) on the path
    for start, stop in ((joint_a, joint_b), (joint_b, joint_a)):
        j = start
        while j > 0 and j != stop:
            if source[j] >= 0 and int(source[j]) not in between:
                between.append(int(source[j]))
            j = parent[j]
    o_rot, o_pos = np.empty((len(parent), 3, 3)), np.empty((len(parent), 3))
    dist = np.empty(len(rows))
    best_name, best = "", np.inf
    for c in between:
        for value in np.linspace(hand.lower[c], hand.upper[c], SWEEP_SAMPLES):
            q = np.ascontiguousarray(hand.neutral(), dtype=float)
            q[c] = value
            tree_kernel.forward(*kin.joints, q, o_rot, o_pos)
            collision_kernel.pair_distances(*arrays[:6], rows, o_rot, o_pos, dist)
            if dist.min() < best:
                best_name, best = hand.joint_names[c], float(dist.min())
    return best_name, best


CONTAINED_TOLERANCE = 1e-12  # [m] a primitive this little outside another of its link still counts as inside it


def _signed_distance(s: CollisionShape, points: np.ndarray) -> np.ndarray:
    """(N,) [m] the signed distance of points (N, 3) (joint frame) to the primitive s."""
    if s.kind == BOX:
        excess = np.abs((points - s.ends[0]) @ s.rotation) - s.half
        outside = np.linalg.norm(np.maximum(excess, 0.0), axis=1)
        return np.where(outside > 0.0, outside, excess.max(axis=1))
    d = s.ends[1] - s.ends[0]
    length2 = float(d @ d)
    t = np.clip((points - s.ends[0]) @ d / length2, 0.0, 1.0) if length2 > 0 else np.zeros(len(points))
    return np.linalg.norm(points - (s.ends[0] + np.outer(t, d)), axis=1) - s.radius


def _inside(a: CollisionShape, b: CollisionShape) -> bool:
    """Whether primitive a lies inside b. Exact: the signed distance to b is convex, so over a box it is largest
    at a corner, and over a capsule at an end of its axis, plus its radius."""
    if a.kind == BOX:
        signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
        corners = a.ends[0] + (signs * a.half) @ a.rotation.T
        return bool(_signed_distance(b, corners).max() <= CONTAINED_TOLERANCE)
    return bool(_signed_distance(b, a.ends).max() + a.radius <= CONTAINED_TOLERANCE)


def _without_contained(shapes: list[CollisionShape]) -> tuple[list[CollisionShape], int]:
    """The shapes less those inside another primitive of their link (the Shadow hand's spheres at the ends of
    its middle phalanges' cylinders: their capsules contain them), and how many were dropped. The link's
    primitives cover the same space, and every pair they made is measured by the primitive that holds them, at
    a distance no larger: the same constraints, fewer of them to measure a frame."""
    kept: list[CollisionShape] = []
    for i, s in enumerate(shapes):
        # inside another that is not inside it in turn; of identical ones (each inside the other) the first stays
        if not any(
            j != i and o.link == s.link and _inside(s, o) and (j < i or not _inside(o, s)) for j, o in enumerate(shapes)
        ):
            kept.append(s)
    return kept, len(shapes) - len(kept)


def _first_time(urdf: Path, what: tuple) -> bool:
    key = (str(urdf), what)
    if key in _warned:
        return False
    _warned.add(key)
    return True


def _arrays(shapes: list[CollisionShape], pairs: list[tuple[int, int]], pinch: list[int]) -> CollisionArrays:
    n = len(shapes)
    bounds = [s.bounding_sphere() for s in shapes]
    return CollisionArrays(
        np.array([s.kind for s in shapes], dtype=np.int64),
        np.array([s.joint for s in shapes], dtype=np.int64),
        np.array([s.ends for s in shapes], dtype=float).reshape(n, 2, 3),
        np.array([s.radius for s in shapes], dtype=float),
        np.array([s.rotation for s in shapes], dtype=float).reshape(n, 3, 3),
        np.array([s.half for s in shapes], dtype=float).reshape(n, 3),
        np.array([c for c, _ in bounds], dtype=float).reshape(n, 3),
        np.array([r for _, r in bounds], dtype=float),
        np.array(pairs, dtype=np.int64).reshape(-1, 2),
        np.array(pinch, dtype=np.int64),
    )
