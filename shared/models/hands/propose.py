"""`handmap hands init`: a complete hand folder proposed from a URDF alone, each decision with its reason.

Every guess is geometric, made at the URDF's zero pose (clamped into the limits, joints on no finger at their held
angle), so the same URDF always gives the same proposal:

- **fingers** are the unbranched chains of revolute joints that end in a leaf; revolute joints above a branching
  (a wrist) belong to no finger and are held still (`[held]`);
- the **thumb** is the chain that opposes the others: its base lies apart from theirs and it points elsewhere;
- the **hand frame**: y the mean knuckle-to-tip direction of the other fingers, x along their knuckle row towards
  the thumb's side, z = x × y; the fingers flexing towards +z (the larger side of their joint ranges) is a right
  hand, towards −z a left one, whose x is then flipped (towards the little finger: a left hand's frame is its
  right twin's mirrored, `shared.core.sides`);
- **index to little** in order along the knuckle row, from the thumb's side;
- the **fingertip**: a link named `*tip*` on fixed joints below the distal link, else the far end of the distal
  link's geometry as `tip_offset`; its axes turned to the convention (x outward, z towards the pad) by `tip_rpy`;
- the **joint map**: each robot joint's tip motion (hand frame; mirrored for a hand of the other side than the
  primary's) against the primary hand's joints' tip motions in the same finger, paired one to one by direction
  (base-to-tip order breaking ties), the sign from the direction, an offset only where the two ranges barely
  overlap; `[coupled]` from the `<mimic>` tags.
"""

from __future__ import annotations

import math
import shutil
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin
from scipy.optimize import linear_sum_assignment

from shared.core.c_output import silenced
from shared.core.errors import HandFileError, UrdfError
from shared.core.sides import MIRROR_X
from shared.models.hands.bundle import portable_urdf
from shared.models.hands.config import FINGER_NAMES
from shared.models.hands.registry import load_hand
from shared.models.hands.urdf_tree import UrdfTree, geometry_points, read_tree

CAP = 2e-3  # [m] geometry within this of the distal link's far end makes its tip
STEP = 1e-4  # [rad] finite-difference step for tip motions


class ProposedFinger(NamedTuple):
    name: str
    joints: tuple[str, ...]  # base to tip, coupled ones included
    tip: str  # link
    tip_offset: tuple[float, float, float] | None  # [m] in the tip link, None: the link's origin
    tip_rpy: tuple[float, float, float] | None  # [rad] axes to the convention, None: the link's axes already are
    base: str  # link whose origin is the finger's base
    why: str


class ProposedMapEntry(NamedTuple):
    joint: str
    source: str  # primary-hand joint
    scale: float
    offset: float  # [rad]
    cosine: float  # of the two tip motions, hand frames
    why: str


class Proposal(NamedTuple):
    name: str
    urdf: Path
    side: str  # "right" or "left"
    origin: np.ndarray  # (3,) [m] hand frame origin, root link
    x_axis: np.ndarray  # (3,) root link
    y_axis: np.ndarray  # (3,) root link
    fingers: tuple[ProposedFinger, ...]
    held: dict[str, float]  # joint -> [rad]
    coupled: dict[str, tuple[str, float, float]]
    joint_map: tuple[ProposedMapEntry, ...]
    notes: tuple[str, ...]  # why, in order of the decisions
    seconds: float  # [s] the proposal's computing time

    def summary(self) -> dict:
        """JSON-ready."""

        def r(v: np.ndarray | tuple | None, n: int = 6) -> list[float] | None:
            return None if v is None else [round(float(x), n) for x in v]

        return {
            "name": self.name,
            "urdf": str(self.urdf),
            "side": self.side,
            "frame": {"origin": r(self.origin), "x_axis": r(self.x_axis), "y_axis": r(self.y_axis)},
            "fingers": [
                {
                    "name": f.name,
                    "joints": list(f.joints),
                    "tip": f.tip,
                    "tip_offset": r(f.tip_offset),
                    "tip_rpy": r(f.tip_rpy),
                    "base": f.base,
                    "why": f.why,
                }
                for f in self.fingers
            ],
            "held": self.held,
            "coupled": {j: {"driver": d, "multiplier": m, "offset": o} for j, (d, m, o) in self.coupled.items()},
            "joint_map": [e._asdict() for e in self.joint_map],
            "notes": list(self.notes),
            "seconds": round(self.seconds, 4),
        }


def _unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else v * 0.0


class _Pose:
    """The URDF's full Pinocchio model (every revolute joint independent) placed at one pose."""

    def __init__(self, tree: UrdfTree):
        self.tree = tree
        try:
            with silenced(1, 2):
                self.model = pin.buildModelFromUrdf(str(tree.path))
        except (RuntimeError, ValueError) as exc:
            raise UrdfError(f"{tree.path}: Pinocchio cannot build a model ({exc})") from None
        self.data = self.model.createData()
        self.idx = {j.name: self.model.joints[self.model.getJointId(j.name)].idx_q for j in tree.info.movable}
        self.q = np.zeros(self.model.nq)
        for j in tree.info.movable:
            self.q[self.idx[j.name]] = min(max(0.0, j.lower), j.upper)
        self.place(self.q)

    def place(self, q: np.ndarray) -> None:
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)

    def link(self, name: str) -> pin.SE3:
        return self.data.oMf[self.model.getFrameId(name, pin.BODY)]

    def joint_origin(self, name: str) -> np.ndarray:
        return self.data.oMi[self.model.getJointId(name)].translation.copy()

    def point(self, link: str, offset: np.ndarray) -> np.ndarray:
        m = self.link(link)
        return m.rotation @ offset + m.translation

    def motion(self, joints: dict[str, float], link: str, offset: np.ndarray) -> np.ndarray:
        """d point / d s [m/rad], root frame, when each joint j moves by joints[j] * s (a driver with its mimics)."""
        out = []
        for sign in (1.0, -1.0):
            q = self.q.copy()
            for j, mult in joints.items():
                q[self.idx[j]] += sign * STEP * mult
            self.place(q)
            out.append(self.point(link, offset))
        self.place(self.q)
        return (out[0] - out[1]) / (2 * STEP)


def _chains(tree: UrdfTree) -> tuple[list[list[str]], list[str]]:
    """(fingers: revolute chains base to tip ending in a leaf, held: revolute joints above a branching)."""
    movable = {j.name for j in tree.info.movable}

    def revolute_below(link: str) -> list[str]:
        out = []
        for j in tree.child_joints.get(link, ()):
            out += [j.name] if j.name in movable else revolute_below(j.child)
        return out

    fingers, held = [], []

    def walk(joint: str) -> None:
        chain = [joint]
        below = revolute_below(tree.info.joint(joint).child)
        while len(below) == 1:
            chain.append(below[0])
            below = revolute_below(tree.info.joint(below[0]).child)
        if below:
            held.extend(chain)
            for j in below:
                walk(j)
        else:
            fingers.append(chain)

    top = revolute_below(tree.info.root_link)
    if len(top) == 1:
        walk(top[0])
    else:
        for j in top:
            walk(j)
    return fingers, held


def _tip_point(tree: UrdfTree, pose: _Pose, chain: list[str]) -> tuple[str, np.ndarray | None, str]:
    """(link, offset in it or None, why) of a finger's tip point."""
    distal = tree.info.joint(chain[-1]).child
    below = tree.fixed_subtree(distal)
    named = [link for link in below[1:] if "tip" in link.lower()]
    if named:
        return named[0], None, f"link {named[0]!r} on a fixed joint below the distal link {distal!r}"
    last = pose.joint_origin(chain[-1])
    before = pose.joint_origin(chain[-2]) if len(chain) > 1 else pose.link(tree.info.joint(chain[0]).parent).translation
    outward = _unit(last - before)
    if not outward.any():
        outward = _unit(last - pose.link(tree.info.root_link).translation)
    m = pose.link(distal)
    u = m.rotation.T @ outward  # distal frame
    points = []
    for link in below:
        rel = m.inverse() * pose.link(link)
        info = tree.links[link]
        for g in info.collisions or info.visuals:
            p = geometry_points(g)
            if len(p):
                points.append(p @ rel.rotation.T + rel.translation)
    if points:
        pts = np.vstack(points)
        proj = pts @ u
        cap = pts[proj >= proj.max() - CAP]
        offset = cap.mean(axis=0)
        why = f"far end of the distal link {distal!r}'s geometry ({len(pts)} points), as an offset in it"
    else:
        length = float(np.linalg.norm(last - before)) or 0.02
        offset = u * length
        why = f"distal link {distal!r} has no geometry: one previous segment ({length * 1e3:.1f} mm) beyond its joint"
    return distal, offset, why


def _rpy(r: np.ndarray) -> tuple[float, float, float]:
    roll, pitch, yaw = pin.rpy.matrixToRpy(r)
    return float(roll), float(pitch), float(yaw)


class _Geometry(NamedTuple):
    """The chains at the proposal's pose [m, URDF root frame]: what the finger naming and the frame are read from."""

    chains: list[list[str]]  # revolute joints of each chain, base to tip
    tips: list[tuple[str, np.ndarray | None, str]]  # per chain: tip link, offset in it (or None), why
    tip_pos: np.ndarray  # (C, 3) fingertip points
    first: np.ndarray  # (C, 3) first joint of each chain
    knuckle: np.ndarray  # (C, 3) the joint four from the tip (an MCP), or the first
    direction: np.ndarray  # (C, 3) unit vectors first joint → tip


def _geometry(tree: UrdfTree, pose: _Pose, chains: list[list[str]]) -> _Geometry:
    tips = [_tip_point(tree, pose, c) for c in chains]
    tip_pos = np.array([pose.point(t, np.zeros(3) if o is None else o) for t, o, _ in tips])
    first = np.array([pose.joint_origin(c[0]) for c in chains])
    knuckle = np.array([pose.joint_origin(c[max(0, len(c) - 4)]) for c in chains])
    direction = np.array([_unit(t - b) for t, b in zip(tip_pos, first)])
    return _Geometry(chains, tips, tip_pos, first, knuckle, direction)


def _thumb(g: _Geometry, notes: list[str]) -> int:
    """The chain apart from the others' bases and pointing elsewhere."""
    n = len(g.chains)
    spread = np.mean([np.linalg.norm(a - b) for a in g.first for b in g.first]) or 1.0
    scores = []
    for i in range(n):
        others = [k for k in range(n) if k != i]
        mean_dir = _unit(g.direction[others].mean(axis=0))
        angle = math.acos(float(np.clip(g.direction[i] @ mean_dir, -1, 1)))
        apart = float(np.linalg.norm(g.first[i] - g.first[others].mean(axis=0))) / spread
        scores.append(angle + apart)
    thumb = int(np.argmax(scores))
    notes.append(
        f"thumb: the chain ending in {g.tips[thumb][0]!r} (opposition score {scores[thumb]:.2f}, next "
        f"{sorted(scores)[-2]:.2f}: its base lies apart from the others' and it points elsewhere)"
    )
    return thumb


def _flex_votes(tree: UrdfTree, pose: _Pose, g: _Geometry, rest: list[int], n: np.ndarray) -> float:
    """> 0 where the fingers flex towards +n: each joint's larger range side, the tip motion it gives."""
    vote = 0.0
    for k in rest:
        tip, off, _ = g.tips[k]
        s = 0.0
        for j in g.chains[k]:
            u = tree.info.joint(j)
            asym = (u.upper + u.lower) / (u.upper - u.lower)
            if abs(asym) < 0.1:
                continue
            m = pose.motion({j: 1.0}, tip, np.zeros(3) if off is None else off)
            s += math.copysign(1.0, asym) * float(m @ n)
        vote += float(np.sign(s))
    return vote


def _hand_frame(
    tree: UrdfTree, pose: _Pose, g: _Geometry, thumb: int, rest: list[int], notes: list[str]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    """x along the knuckle row towards the thumb's side, y along the fingers, z = x × y; and the hand's side."""
    y = _unit(g.direction[rest].mean(axis=0))
    thumb_tip = g.tip_pos[thumb]
    if len(rest) >= 2:
        row_centre = g.knuckle[rest].mean(axis=0)
        centred = g.knuckle[rest] - row_centre
        x = np.linalg.svd(centred - np.outer(centred @ y, y))[2][0]
        x = _unit(x - (x @ y) * y)
        if not x.any():  # the knuckles lie along y: x across the line from them to the thumb
            x = _unit(np.cross(y, g.first[thumb] - row_centre))
            if not x.any():
                x = _unit(np.cross(y, np.eye(3)[int(np.argmin(np.abs(y)))]))
            notes.append("the knuckles lie along the fingers' direction: x taken across the thumb's side")
        side_of_thumb = float((g.first[thumb] - row_centre) @ x)
        row = float(np.ptp(centred @ x)) or 1.0
        if abs(side_of_thumb) > 0.25 * row:
            x = x if side_of_thumb > 0 else -x
            z = np.cross(x, y)
            vote = _flex_votes(tree, pose, g, rest, z) + float(np.sign((thumb_tip - row_centre) @ z))
            side = "left" if vote < 0 else "right"
            notes.append(
                f"x along the knuckle row towards the thumb's side; the fingers flex towards "
                f"{'-' if side == 'left' else '+'}z (vote {vote:+.0f}): a {side} hand"
            )
            if side == "left":
                # A left hand's frame is its right twin's mirrored (shared.core.sides): x towards the little
                # finger, so that z = x × y is the palm normal again and the frame stays right-handed.
                x = -x
                notes.append(
                    "a left hand: x flipped to run towards the little finger, so that z = x × y points out of the "
                    "palm (the fingers flex towards +z) and the hand reads as its right twin mirrored (x -> -x)"
                )
        else:
            vote = _flex_votes(tree, pose, g, rest, np.cross(x, y))
            x = x if vote >= 0 else -x
            side = "right"
            notes.append(
                "the thumb faces the middle of the knuckle row: x's sign chosen so that the fingers flex "
                "towards +z (a right hand; left and right cannot be told apart)"
            )
    else:
        z = thumb_tip - g.tip_pos[rest[0]]
        z = _unit(z - (z @ y) * y)
        x = np.cross(y, z)
        side = "right"
        notes.append("one finger besides the thumb: z is the way it closes, towards the thumb (a right hand)")
    return x, y, np.cross(x, y), side


def _palm_origin(tree: UrdfTree, pose: _Pose, chains: list[list[str]], notes: list[str]) -> np.ndarray:
    """The origin of the link every finger branches from (the palm), at the pose."""

    def ancestors(link: str) -> list[str]:
        out = [link]
        while out[-1] in tree.parent_joint:
            out.append(tree.parent_joint[out[-1]].parent)
        return out[::-1]

    paths = [ancestors(tree.info.joint(c[0]).parent) for c in chains]
    palm = tree.info.root_link
    for level in zip(*paths):
        if len(set(level)) != 1:
            break
        palm = level[0]
    notes.append(f"hand frame origin at the link {palm!r}, from which every finger branches")
    return pose.link(palm).translation.copy()


def _finger(
    tree: UrdfTree, pose: _Pose, g: _Geometry, k: int, name: str, rest: list[int], z: np.ndarray
) -> ProposedFinger:
    """Chain k as the finger `name`, its tip axes turned to the convention (x outward, z towards the pad)."""
    chain, (tip, off, why) = g.chains[k], g.tips[k]
    off_v = np.zeros(3) if off is None else off
    tx = _unit(g.tip_pos[k] - pose.joint_origin(chain[-1]))
    if not tx.any():
        tx = g.direction[k]
    m = pose.motion({chain[-1]: 1.0}, tip, off_v)
    if name == "thumb":
        toward = g.tip_pos[rest].mean(axis=0) - g.tip_pos[k]
        flex = 1.0 if m @ toward >= 0 else -1.0
    else:
        flex = 1.0 if m @ z >= 0 else -1.0
    tz = _unit(flex * m - (flex * m @ tx) * tx)
    desired = np.column_stack([tx, np.cross(tz, tx), tz])
    local = pose.link(tip).rotation.T @ desired
    rpy = None if np.allclose(local, np.eye(3), atol=1e-6) else _rpy(local)
    base_joint = 0 if name == "thumb" else max(0, len(chain) - 4)
    return ProposedFinger(
        name,
        tuple(chain),
        tip,
        None if off is None else (float(off[0]), float(off[1]), float(off[2])),
        rpy,
        tree.info.joint(chain[base_joint]).child,
        why + ("" if rpy is None else "; axes turned to x outward, z towards the pad (tip_rpy)"),
    )


def propose(urdf: Path, name: str | None = None, primary: str = "paradigmatic") -> Proposal:
    """A hand folder's content proposed for `urdf`; `UrdfError`/`HandFileError` naming the file when it cannot be."""

    started = time.perf_counter()
    urdf = Path(urdf)
    tree = read_tree(urdf)
    if missing := tree.missing_meshes():
        raise HandFileError(f"{urdf}: mesh file(s) not found: {', '.join(missing)}")
    if not tree.info.movable:
        raise UrdfError(f"{urdf}: no revolute joints, so no fingers (a hand needs at least a thumb and a finger)")
    chains, held_joints = _chains(tree)
    if len(chains) < 2:
        raise UrdfError(
            f"{urdf}: its revolute joints form a single finger ({', '.join(chains[0])}); a hand needs a thumb and "
            "at least one finger"
        )
    if len(chains) > len(FINGER_NAMES):
        raise UrdfError(f"{urdf}: {len(chains)} fingers found; handmap names at most {len(FINGER_NAMES)}")
    notes: list[str] = []
    pose = _Pose(tree)
    mimics = {j.name: (j.mimic.driver, j.mimic.multiplier, j.mimic.offset) for j in tree.info.joints if j.mimic}
    held = {j: float(pose.q[pose.idx[j]]) for j in held_joints}
    if held:
        notes.append(f"joints on no finger, held at their zero pose (clamped to the limits): {held}")
    g = _geometry(tree, pose, chains)
    thumb = _thumb(g, notes)
    rest = [k for k in range(len(chains)) if k != thumb]
    x, y, z, side = _hand_frame(tree, pose, g, thumb, rest, notes)
    towards_thumb = x if side == "right" else -x
    order = sorted(rest, key=lambda k: -float(g.knuckle[k] @ towards_thumb))
    names = {thumb: "thumb"} | {k: FINGER_NAMES[1 + i] for i, k in enumerate(order)}
    notes.append(
        f"index to little in order along x{' (increasing: a left hand)' if side == 'left' else ''}: "
        + ", ".join(f"{names[k]}={chains[k][-1]}" for k in order)
    )
    origin = _palm_origin(tree, pose, chains, notes)
    fingers = [_finger(tree, pose, g, k, names[k], rest, z) for k in [thumb, *order]]
    rotation = np.column_stack([x, y, z])
    joint_map = _joint_map(tree, pose, fingers, rotation, side, mimics, load_hand(primary), notes)
    return Proposal(
        name=name or tree.info.robot_name or urdf.stem,
        urdf=urdf,
        side=side,
        origin=origin,
        x_axis=x,
        y_axis=y,
        fingers=tuple(fingers),
        held=held,
        coupled=mimics,
        joint_map=tuple(joint_map),
        notes=tuple(notes),
        seconds=time.perf_counter() - started,
    )


def _joint_map(tree, pose, fingers, rotation, side, mimics, ph, notes) -> list[ProposedMapEntry]:
    """Each finger's actuated joints paired with the primary finger's joints by the tip motions they give; a hand
    of the other side than the primary's compared as its twin would be, its tip motions mirrored (x -> -x)."""
    mirror = MIRROR_X if side != ph.config.side else np.eye(3)
    # Two poses on each hand: the zero pose (straight fingers, where a joint along a finger moves nothing) and
    # mid-range; the cosines are averaged.
    jacs = [ph.tip_jacobians(ph.neutral()), ph.tip_jacobians(ph.mid_range())]
    zero, mid = pose.q.copy(), pose.q.copy()
    held = {j.name for j in tree.info.movable} - {j for f in fingers for j in f.joints}
    for j in tree.info.movable:
        if j.name not in held:
            mid[pose.idx[j.name]] = (j.lower + j.upper) / 2
    out = []
    for f in fingers:
        row = ph.fingers.index(f.name) if f.name in ph.fingers else None
        if row is None:
            raise UrdfError(f"{tree.path}: the primary hand has no {f.name} to follow")
        cols = ph.finger_joint_index[f.name]
        p_names = [ph.joint_names[c] for c in cols]
        actuated = [j for j in f.joints if j not in mimics]
        offset = np.zeros(3) if f.tip_offset is None else np.array(f.tip_offset)
        cosines, norms = [], []
        for jac, q in zip(jacs, (zero, mid)):
            p_dirs = np.array([_unit(jac[row, :3, c]) for c in cols])
            pose.q = q
            pose.place(q)
            motions = []
            for j in actuated:
                moving = {j: 1.0} | {m: mult for m, (d, mult, _) in mimics.items() if d == j}
                motions.append(mirror @ rotation.T @ pose.motion(moving, f.tip, offset))
            norms.append(np.linalg.norm(motions, axis=1))
            cosines.append(np.array([_unit(v) for v in motions]) @ p_dirs.T)  # (n, m)
        # The zero pose, except for a joint that barely moves the tip there (one along a straight finger).
        degenerate = norms[0] < 0.1 * norms[0].max()
        cos = np.where(degenerate[:, None], cosines[1], cosines[0])
        n, m = cos.shape
        copies = -(-n // m)  # each primary joint used up to this many times, later uses penalised
        score = np.hstack([np.abs(cos) - 0.5 * c for c in range(copies)])
        # Ties (parallel flexion axes) go by position along the finger: from the base, or from the tip where the
        # robot finger has more joints than the human one (an extra metacarpal joint).
        rank = np.arange(n)[:, None] - (n - m if n > m else 0)
        prior = np.abs(rank - np.tile(np.arange(m), copies)[None, :])
        rows, picks = linear_sum_assignment(-(score - 0.1 * prior))
        for i, pick in zip(rows, picks):
            j, jp = actuated[i], pick % m
            c = float(cos[i, jp])
            scale = 1.0 if c >= 0 else -1.0
            u, lo, hi = tree.info.joint(j), ph.lower[cols[jp]], ph.upper[cols[jp]]
            mapped = sorted((scale * lo, scale * hi))
            overlap = min(mapped[1], u.upper) - max(mapped[0], u.lower)
            narrow = min(mapped[1] - mapped[0], u.upper - u.lower)
            off = 0.0
            why = f"tip motions' cosine {c:+.2f}"
            if overlap < 0.5 * narrow:
                off = round((u.lower + u.upper) / 2 - scale * (lo + hi) / 2, 4)
                shared = overlap if overlap > 0 else 0.0  # (max() would keep a -0.0)
                why += f"; ranges overlap {shared:.2f} of {narrow:.2f} rad, so mid-range onto mid-range"
            if abs(c) < 0.5:
                notes.append(f"{j} <- {p_names[jp]}: weak match (cosine {c:+.2f}); check it")
            out.append(ProposedMapEntry(j, p_names[jp], scale, off, round(c, 4), why))
    pose.q = zero
    pose.place(zero)
    order = {j: i for i, j in enumerate(j for f in fingers for j in f.joints)}
    return sorted(out, key=lambda e: order[e.joint])


def _vec(v: np.ndarray | tuple) -> str:
    return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"


def toml_text(p: Proposal, urdf_name: str = "hand.urdf") -> str:
    lines = [
        f"# Proposed by `handmap hands init {p.urdf.name}`: every value is a guess; edit any of them.",
        f"# Check the result with `handmap hands check <this folder>`. A {p.side} hand.",
        f'name = "{p.name}"',
        f'title = "{p.name} (proposed from {p.urdf.name})"',
        'role = "target"',
        f'side = "{p.side}"',
        f'urdf = "{urdf_name}"',
        "",
        "# Hand frame in the root link: x along the knuckle row (little -> index), y along the fingers."
        if p.side == "right"
        else "# Hand frame in the root link: x along the knuckle row (index -> little: a left hand), y along the "
        "fingers.",
        "[frame]",
        f"origin = {_vec(p.origin)}",
        f"x_axis = {_vec(p.x_axis)}",
        f"y_axis = {_vec(p.y_axis)}",
    ]
    for f in p.fingers:
        lines += ["", f"# {f.why}", f"[fingers.{f.name}]", "joints = [" + ", ".join(f'"{j}"' for j in f.joints) + "]"]
        lines.append(f'tip = "{f.tip}"')
        if f.tip_offset is not None:
            lines.append(f"tip_offset = {_vec(f.tip_offset)}")
        if f.tip_rpy is not None:
            lines.append(f"tip_rpy = {_vec(f.tip_rpy)}")
        lines.append(f'base = "{f.base}"')
    if p.held:
        lines += ["", "# Joints on no finger (a wrist): held still at these angles [rad].", "[held]"]
        lines += [f"{j} = {v:.6g}" for j, v in p.held.items()]
    if p.coupled:
        lines += ["", "# From the URDF's <mimic> tags.", "[coupled]"]
        lines += [
            f'{j} = {{ driver = "{d}", multiplier = {m:g}, offset = {o:g} }}' for j, (d, m, o) in p.coupled.items()
        ]
    lines += [
        "",
        "# target joint = scale * primary joint + offset [rad], found by comparing tip motions.",
        "[joint_map]",
    ]
    for e in p.joint_map:
        lines.append(f'{e.joint} = {{ from = "{e.source}", scale = {e.scale:g}, offset = {e.offset:g} }}  # {e.why}')
    return "\n".join(lines) + "\n"


def readme_text(p: Proposal) -> str:
    notes = "\n".join(f"- {n}" for n in p.notes)
    return (
        f"# {p.name}\n\nProposed by `handmap hands init` from `{p.urdf.name}`; the URDF is copied unchanged as "
        "`hand.urdf`, with the meshes it names.\n\nSay here what the hand is, where the URDF comes from and under "
        f"which licence, and what was changed in `hand.toml` after the proposal.\n\n## What `init` decided\n\n{notes}\n"
    )


def write_folder(p: Proposal, out: Path) -> Path:
    """Copy the URDF (as hand.urdf) and its meshes into `out` and write hand.toml and README.md there."""
    out = Path(out)
    if (out / "hand.toml").exists():
        raise HandFileError(f"{out}: already holds a hand.toml; give another --out or remove it")
    out.mkdir(parents=True, exist_ok=True)
    text, meshes = portable_urdf(p.urdf)
    for rel, source in meshes.items():
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(source, out / rel)
    (out / "hand.urdf").write_text(text)
    (out / "hand.toml").write_text(toml_text(p))
    (out / "README.md").write_text(readme_text(p))
    return out
