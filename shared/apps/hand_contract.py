"""`handmap hands check`: the whole hand-folder contract of hands/README.md on any folder, item by item.

Each item is PASS, WARN or FAIL. FAIL is what cannot work (the folder does not load in Pinocchio or the simulator,
a motor without force, a joint map naming no primary joint); WARN is what works but less well (a joint-map entry
that moves its tip against or across its primary joint's motion), what the simulator patches itself (missing or
implausible inertials, fingertips without collision geometry), or a convention the mapper's figures rely on.
The reach and tip-to-tip items report, per finger, the closest thumb–finger tip distance the kinematics allow
and the one a short tip-to-tip mapping reaches.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.algorithms.mapping.reach import closest_approach
from shared.core.c_output import silenced
from shared.core.errors import HandmapError
from shared.core.sides import MIRROR_X
from shared.models.hands.config import load_hand_config
from shared.models.hands.kinematics import HandKinematics
from shared.models.hands.registry import PRIMARY_BY_SIDE, load_hand
from shared.models.hands.urdf_tree import UrdfTree, read_tree
from shared.models.human.motions import PH_TOUCH, tip_to_tip

PASS, WARN, FAIL = "PASS", "WARN", "FAIL"
MASS_RANGE = (1e-4, 5.0)  # [kg] a plausible link of a hand
CONTACT_MARGIN = 2e-3  # [m] tip-to-tip: the mapped gap may exceed the reachable minimum by this
FRAMES = 2000  # tip-to-tip frames mapped, as `bench mapper --frames 2000` (about 1 s)
# A joint-map entry moving its tip more than 120 deg away from its primary joint's motion (cosine below -0.5)
# moves it against that joint rather than across it. On a flexion entry that is a finger closing while the human's
# opens: FAIL. Abduction and thumb entries stay WARN: curated hands (dlr_hit2, ubhand4) turn abduction by
# convention, and thumbs differ. The margins measured: every finger flexion entry of the built-in hands and of the
# Shadow hand's proposals is at +0.93 or above; the Shadow hand's left URDF proposed in the right-hand frame (before
# left hands had their own) gave -0.92 to -0.93.
REVERSED_BELOW = -0.5
# tip-to-tip's joint phase: a TH finger whose opening (base-to-tip distance) changes against the PH finger's (the
# cosine of the frame-to-frame changes below 0: on balance it closes while the primary's opens) hides behind a good
# contact, because the Cartesian phase takes over near it (the Shadow left in the right-hand frame: contact at
# 0.01 mm, the index's cosine -0.88). Measured on the built-in hands and the Shadow hand's proposals: +0.24 (the
# Shadow's little finger, whose metacarpal joint follows little_mcp) to +1.00.
FOLLOWS_BELOW = 0.0
FLEXION_NORMAL = 0.7  # a primary joint whose tip motion is this close to the palm normal (|cos| >= 0.7) flexes


class CheckItem(NamedTuple):
    name: str
    status: str  # PASS, WARN or FAIL
    detail: str
    data: dict[str, Any] | None = None  # figures behind the detail, JSON-ready


class CheckReport(NamedTuple):
    folder: Path
    items: tuple[CheckItem, ...]

    @property
    def status(self) -> str:
        statuses = {i.status for i in self.items}
        return FAIL if FAIL in statuses else WARN if WARN in statuses else PASS

    def item(self, name: str) -> CheckItem:
        for i in self.items:
            if i.name == name:
                return i
        raise KeyError(name)

    def summary(self) -> dict:
        return {"folder": str(self.folder), "status": self.status, "items": [i._asdict() for i in self.items]}


def check_folder(folder: Path, primary: str | None = None, mapping: bool = True) -> CheckReport:
    """Every item of the contract on `folder`; stops after the first item that leaves nothing to check.
    `mapping=False` skips the reach and tip-to-tip items (the slow ones, about a second per hand). `primary`: by
    default the built-in primary hand of the folder's side (`PRIMARY_BY_SIDE`)."""
    folder = Path(folder)
    items: list[CheckItem] = []

    def done() -> CheckReport:
        return CheckReport(folder, tuple(items))

    try:
        config = load_hand_config(folder)
        items.append(CheckItem("config", PASS, f"{folder / 'hand.toml'} reads: {len(config.fingers)} fingers"))
    except HandmapError as exc:
        items.append(CheckItem("config", FAIL, str(exc)))
        return done()
    try:
        tree = read_tree(config.urdf)
    except HandmapError as exc:
        items.append(CheckItem("urdf", FAIL, str(exc)))
        return done()
    missing = tree.missing_meshes()
    items.append(
        CheckItem("meshes", FAIL, f"mesh file(s) not found: {missing}", {"missing": missing})
        if missing
        else CheckItem("meshes", PASS, f"{len({g.mesh for g in tree.meshes()})} mesh files found")
    )
    try:
        hand = HandKinematics(config)
        items.append(CheckItem("pinocchio", PASS, f"loads: nq {hand.nq}, {len(hand.full_joint_names)} joints"))
    except HandmapError as exc:
        items.append(CheckItem("pinocchio", FAIL, str(exc)))
        return done()
    items.append(_simulator(hand) if not missing else CheckItem("simulator", FAIL, "not tried: meshes missing"))
    items.append(_limits(hand))
    items.append(_inertials(tree))
    items.append(_tip_collision(tree, hand))
    if config.role == "target":
        items.append(collision_model_item(hand))
    items.append(_tip_axes(hand))
    items.append(_hand_frame(hand))
    if config.role == "target":
        primary = primary or PRIMARY_BY_SIDE[config.side]
        items.append(_joint_map(hand, primary))
        if mapping and "unknown" not in (items[-1].data or {}):  # (a map that runs, even a failing one, is mapped)
            items += _mapping(hand, primary)
    return done()


def _simulator(hand: HandKinematics) -> CheckItem:

    with silenced(1):  # PyBullet prints its build time on import
        from shared.algorithms.simulation import SimulatedHand
    try:
        with SimulatedHand(hand) as sim:
            sim.reset(hand.neutral())
            pos, _ = sim.tip_poses()
            err = float(np.abs(pos - hand.tip_positions(hand.neutral())).max())
    except HandmapError as exc:
        return CheckItem("simulator", FAIL, str(exc))
    status = PASS if err < 1e-5 else WARN
    return CheckItem(
        "simulator",
        status,
        f"PyBullet loads it; fingertips agree with Pinocchio to {err * 1e3:.4f} mm at the neutral pose"
        + ("" if status == PASS else " (a tip given by tip_offset: the simulator reports the tip link's origin)"),
        {"tip_difference_mm": round(err * 1e3, 6)},
    )


def _limits(hand: HandKinematics) -> CheckItem:
    bad = [j.name for j in hand.urdf.movable if not (j.lower < j.upper and j.effort > 0 and j.velocity > 0)]
    if bad:
        return CheckItem(
            "limits", FAIL, f"joint(s) {bad} need lower < upper, effort > 0 and velocity > 0", {"bad": bad}
        )
    return CheckItem("limits", PASS, f"{len(hand.urdf.movable)} revolute joints with limits, effort and velocity")


def _inertials(tree: UrdfTree) -> CheckItem:
    bad = {}
    for name in tree.moving_links():
        inertial = tree.links[name].inertial
        if inertial is None:
            bad[name] = "no <inertial>"
            continue
        m = inertial.moments
        if not MASS_RANGE[0] < inertial.mass < MASS_RANGE[1]:
            bad[name] = f"mass {inertial.mass:g} kg"
        elif m.min() <= 0 or m.max() > m.sum() - m.max() + 1e-15:
            bad[name] = f"principal moments {np.round(m, 12).tolist()} (positive, triangle inequality)"
    if bad:
        return CheckItem(
            "inertials",
            WARN,
            f"implausible inertials (the simulator gives small ones to links it finds implausible): {bad}",
            {"bad": bad},
        )
    return CheckItem("inertials", PASS, f"{len(tree.moving_links())} moving links with plausible inertials")


def _tip_collision(tree: UrdfTree, hand: HandKinematics) -> CheckItem:
    bare = [f.name for f in hand.config.fingers if not tree.links[f.tip].collisions]
    if bare:
        return CheckItem(
            "tip_collision",
            WARN,
            f"fingertip link(s) of {bare} have no collision geometry: the simulator adds a sphere at the tip point",
            {"bare": bare},
        )
    return CheckItem("tip_collision", PASS, "every fingertip link has collision geometry")


def collision_model_item(hand: HandKinematics) -> CheckItem:
    """The mapper's collision model of the hand (shared/models/hands/collision.py): its primitives per link and how
    well they fit, the pairs it checks; WARN for pairs touching at the zero pose (left out: no command could clear
    them, and the simulator leaves them out of its self-collision) and for meshes it cannot read."""
    from shared.models.hands.collision import build_collision_model

    model = build_collision_model(hand)
    info = model.describe()
    ratio = info["mesh_volume_ratio_max"]
    fit = f"; meshes fitted {info['meshes_fitted']}, at most ×{ratio:.2f} their hull's volume" if ratio else ""
    detail = (
        f"{info['shapes']} shapes on {len(info['links'])} links ({info['capsules']} capsules, {info['boxes']} boxes; "
        f"each contains its URDF shape, {info['outside_mm_max']:.2f} mm outside at most{fit}), {info['pairs']} link "
        f"pairs checked ({info['pinch_pairs']} a pinch's)"
    )
    problems = []
    if info["excluded_at_zero_pose"]:
        problems.append("pairs touching at the zero pose, left out: " + ", ".join(info["excluded_at_zero_pose"]))
    if info["unread_meshes"]:
        problems.append(f"meshes it cannot read (their links are not in it): {info['unread_meshes']}")
    if problems:
        return CheckItem("collision_model", WARN, detail + "; " + "; ".join(problems), info)
    return CheckItem("collision_model", PASS, detail, info)


def _last_joint_motion(hand: HandKinematics, q: np.ndarray) -> np.ndarray:
    """(F, 3) [m/rad] hand frame: each fingertip's motion when its finger's last actuated joint turns."""
    jac = hand.tip_jacobians(q)
    return np.array([jac[i, :3, hand.finger_joint_index[f][-1]] for i, f in enumerate(hand.fingers)])


def _tip_axes(hand: HandKinematics) -> CheckItem:
    """x outward along the distal link, z towards the pad (the way the tip moves when the last joint flexes)."""
    q = hand.neutral()
    poses = hand.forward(q)
    motion = _last_joint_motion(hand, q)
    bad = {}
    for i, f in enumerate(hand.fingers):
        chain = hand.chain_points(q, f)
        outward = chain[-1] - chain[-2]
        x = hand.config.frame.rotation @ poses.tip_rotation[i][:, 0]  # root frame, as the chain points
        z = poses.tip_rotation[i][:, 2]
        m = motion[i]
        flexes = m if (f == "thumb" or m[2] >= 0) else -m
        if np.linalg.norm(outward) > 1e-6 and x @ outward <= 0:
            bad[f] = "tip x points back along the distal link"
        elif np.linalg.norm(m) > 1e-9 and abs(z @ flexes) < 0.7 * np.linalg.norm(m):
            bad[f] = "tip z is not the way the last joint moves the tip"
        elif f != "thumb" and z @ flexes < 0:
            bad[f] = "tip z points away from the pad"
    if bad:
        return CheckItem("tip_axes", WARN, f"fingertip axes off the convention: {bad}", {"bad": bad})
    return CheckItem("tip_axes", PASS, "fingertip axes: x outward along the distal link, z towards the pad")


def _hand_frame(hand: HandKinematics) -> CheckItem:
    """Raising a finger's last joint moves its tip to +z; the index lies at larger x than the middle (smaller on a
    left hand, whose frame is its right twin's mirrored)."""
    q0 = hand.neutral()
    before = hand.tip_positions(q0)
    q1 = q0.copy()
    for f in hand.fingers:
        last = hand.finger_joint_index[f][-1]
        q1[last] = min(hand.upper[last], q0[last] + 0.3)
    moved = hand.tip_positions(q1) - before
    problems = [f"{f} flexes towards -z" for f, dz in zip(hand.fingers, moved[:, 2]) if f != "thumb" and dz <= 0]
    names = list(hand.fingers)
    towards_index = -1.0 if hand.config.side == "left" else 1.0
    if "index" in names and "middle" in names:
        index_beyond = towards_index * (before[names.index("index"), 0] - before[names.index("middle"), 0])
        if index_beyond <= 0:
            problems.append(
                f"the index lies at {'larger' if towards_index < 0 else 'smaller'} x than the middle finger"
                + (' (side = "left" in hand.toml: x runs towards the little finger)' if towards_index < 0 else "")
            )
    larger = "larger" if towards_index > 0 else "smaller"
    if problems:
        return CheckItem("hand_frame", WARN, "hand frame off the convention: " + "; ".join(problems))
    side = hand.config.side
    return CheckItem("hand_frame", PASS, f"fingers flex towards +z, the index at {larger} x than the middle ({side})")


def _joint_map(hand: HandKinematics, primary: str) -> CheckItem:
    """Each entry's tip motion (times its scale) against its primary joint's, at the neutral poses (mid-range for
    a joint that barely moves its tip at neutral). FAIL where a flexion entry (its primary joint moving the tip
    mostly along the palm normal) moves the tip against it: the robot finger closes while the human's opens."""

    ph = load_hand(primary)
    cfg = hand.config
    mirror = MIRROR_X if cfg.side != ph.config.side else np.eye(3)  # a hand compared as its twin of the PH's side
    unknown = {j: e.source for j, e in cfg.joint_map.items() if e.source not in ph.joint_names}
    if unknown:
        return CheckItem(
            "joint_map", FAIL, f"entries name joints the primary hand lacks: {unknown}", {"unknown": unknown}
        )
    # The primary's flexion joints: those moving their tip mostly along the palm normal in the flat neutral pose,
    # the thumb's left out (its joints' axes differ from hand to hand: dlr_hit2's thumb MCP moves its tip at -0.70 to
    # the PH's in the neutral poses, and its thumb still meets every finger).
    flat = ph.tip_jacobians(ph.neutral())
    flexing = {
        ph.joint_names[c]
        for i, f in enumerate(ph.fingers)
        if f != "thumb"
        for c in ph.finger_joint_index[f]
        if abs(flat[i, 2, c]) >= FLEXION_NORMAL * np.linalg.norm(flat[i, :3, c]) > 0
    }
    cos, flexion = {}, set()
    for q_th, q_ph in ((hand.neutral(), ph.neutral()), (hand.mid_range(), ph.mid_range())):
        jt, jp = hand.tip_jacobians(q_th), ph.tip_jacobians(q_ph)
        for f in cfg.fingers:
            row, prow = hand.fingers.index(f.name), ph.fingers.index(f.source)
            norms = np.linalg.norm(jt[row, :3, hand.finger_joint_index[f.name]], axis=0)
            for col, n in zip(hand.finger_joint_index[f.name], norms):
                name = hand.joint_names[col]
                if name in cos or n < 0.1 * norms.max():
                    continue
                entry = cfg.joint_map[name]
                a = mirror @ jt[row, :3, col] * entry.scale
                b = jp[prow, :3, ph.joint_names.index(entry.source)]
                denom = np.linalg.norm(a) * np.linalg.norm(b)
                if denom > 1e-12:
                    cos[name] = float(a @ b / denom)
                    if entry.source in flexing:
                        flexion.add(name)
    reversed_ = {j: round(c, 3) for j, c in cos.items() if c < REVERSED_BELOW}
    weak = {j: round(c, 3) for j, c in cos.items() if REVERSED_BELOW <= c < 0.3}
    data = {"cosine": {j: round(c, 4) for j, c in cos.items()}, "flexion": sorted(flexion)}
    closing = {j: c for j, c in reversed_.items() if j in flexion}
    if closing:
        data["closing_against"] = closing
        return CheckItem(
            "joint_map",
            FAIL,
            f"flexion entries moving the tip against their primary joint: {closing} (cosines of the tip motions, "
            f"below {REVERSED_BELOW:g}): the robot finger closes while the human's opens"
            + (
                ' (a left hand? hand.toml says side = "right"; `hands init` proposes a left hand in its own frame)'
                if cfg.side == "right"
                else ""
            ),
            data,
        )
    if reversed_ or weak:
        text = f"against their primary joint: {reversed_}" if reversed_ else ""
        text += ("; " if reversed_ and weak else "") + (f"unlike it: {weak}" if weak else "")
        return CheckItem("joint_map", WARN, f"entries moving the tip {text} (cosines of the tip motions)", data)
    return CheckItem("joint_map", PASS, f"{len(cfg.joint_map)} entries, each moving the tip as its primary joint", data)


def _mapping(hand: HandKinematics, primary: str) -> list[CheckItem]:
    """Closest reachable thumb–finger distance per finger, and the gap a short tip-to-tip mapping leaves while
    the primary hand's tips touch (PH_TOUCH, as in `bench mapper`)."""

    ph = load_hand(primary)
    others = [f for f in hand.fingers if f != "thumb"]
    reach = {f: closest_approach(hand, f).distance for f in others}
    items = [
        CheckItem(
            "reach",
            PASS,
            "closest thumb-finger tip distance the kinematics allow: "
            + ", ".join(f"{f} {d * 1e3:.2f} mm" for f, d in reach.items()),
            {"closest_mm": {f: round(d * 1e3, 4) for f, d in reach.items()}},
        )
    ]
    mapper = Mapper(ph, hand, resolve_parameters(hand.config.mapping, None))
    session = MappingSession(mapper)
    sources = {f: ph.fingers.index(hand.config.finger(f).source) for f in others}
    motion = tip_to_tip(ph, tuple(dict.fromkeys(hand.config.finger(f).source for f in others)))
    gap = dict.fromkeys(others, np.inf)
    thumb = hand.fingers.index("thumb")
    rows = {f: hand.fingers.index(f) for f in others}
    # The joint phase (k = 0): each finger's opening, its base-to-tip distance, on the PH and the TH.
    ph_base, th_base = ph.forward(ph.neutral()).base_position, hand.forward(hand.neutral()).base_position
    openings = np.full((FRAMES, len(others), 2), np.nan)
    for i, t in enumerate(np.linspace(0.0, motion.duration, FRAMES)):
        q_ph = motion(float(t))
        result = session.step(q_ph, None)
        th_tips = hand.tip_positions(result.q)
        ph_tips = ph.tip_positions(q_ph)
        for n, (f, src) in enumerate(sources.items()):
            ph_gap = float(np.linalg.norm(ph_tips[src] - ph_tips[0]))
            th_gap = float(np.linalg.norm(th_tips[rows[f]] - th_tips[thumb]))
            if ph_gap < PH_TOUCH:
                gap[f] = min(gap[f], th_gap)
            if result.k[rows[f]] == 0.0:
                openings[i, n] = (
                    float(np.linalg.norm(ph_tips[src] - ph_base[src])),
                    float(np.linalg.norm(th_tips[rows[f]] - th_base[rows[f]])),
                )
    follows = _joint_phase_follows(openings, others)
    closing = {f: c for f, c in follows.items() if c is not None and c < FOLLOWS_BELOW}
    short = {f: g for f, g in gap.items() if not g <= reach[f] + CONTACT_MARGIN}
    data = {
        "mode": mapper.params.mode,
        "gap_mm": {f: (round(g * 1e3, 4) if np.isfinite(g) else None) for f, g in gap.items()},
        "beyond_closest_mm": {f: (round((g - reach[f]) * 1e3, 4) if np.isfinite(g) else None) for f, g in gap.items()},
        "joint_phase_follows": follows,
    }
    text = ", ".join(
        f"{f} {g * 1e3:.2f} mm ({(g - reach[f]) * 1e3:+.2f})" if np.isfinite(g) else f"{f} never touched"
        for f, g in gap.items()
    )
    phase = ", ".join(f"{f} {c:+.2f}" for f, c in follows.items() if c is not None)
    status = FAIL if closing else WARN if short else PASS
    items.append(
        CheckItem(
            "tip_to_tip",
            status,
            f"mapped thumb-finger gap while the primary tips touch ({mapper.params.mode} mode), beyond the closest "
            f"reachable: {text}"
            + (f"; more than {CONTACT_MARGIN * 1e3:g} mm beyond it: {list(short)}" if short else "")
            + f"; joint phase (k = 0), each TH finger's opening against the PH's: {phase or 'no frames'}"
            + (f"; {list(closing)} close while the primary's open (below {FOLLOWS_BELOW:g})" if closing else ""),
            data,
        )
    )
    return items


def _joint_phase_follows(openings: np.ndarray, fingers: list[str]) -> dict[str, float | None]:
    """Per finger, the cosine of the frame-to-frame changes of the TH finger's opening (base-to-tip distance) with
    the PH finger's, over consecutive joint-phase frames (`openings` (frames, fingers, 2) [m], NaN outside the
    joint phase): +1 where the TH finger opens and closes with the PH's, -1 where it closes while the PH's opens;
    None without motion."""
    out: dict[str, float | None] = {}
    for n, f in enumerate(fingers):
        change = np.diff(openings[:, n], axis=0)
        change = change[np.isfinite(change).all(axis=1)]
        norms = np.linalg.norm(change, axis=0)
        out[f] = round(float(change[:, 0] @ change[:, 1] / norms.prod()), 4) if norms.min() > 1e-9 else None
    return out
