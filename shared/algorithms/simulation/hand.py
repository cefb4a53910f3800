"""A target hand in PyBullet: position-controlled joints, coupled joints driven like their drivers, fingertip
poses and per-finger contacts, all in the hand's own frame and joint order.

Self-collision is on (`SimulationSettings.self_collision`): a simulated finger cannot pass through another or the
palm, as a real one cannot: the pairs of links on different fingers, and a finger's links against the palm's, the
pairs the mapper's collision step keeps apart (`shared/models/hands/collision.py`). Left out: a link and its
parent (they meet at their joint), the links of one finger among themselves (their joints' design keeps them
apart; their approximate URDF shapes overlap at a flexed joint), the pairs the collision model leaves out because
they touch at the zero pose, and any other pair already overlapping there in PyBullet's own geometry (a model's
overlap, which would push the hand apart at the first step). Cylinders are Bullet's implicit cylinders, not their
hulls, which read ~1 mm larger.

PyBullet ignores URDF mimic tags, so every command is expanded to the full joint vector here
(`HandKinematics.full_positions`) — the same expansion Pinocchio applies, so both agree on every fingertip.
One instance owns one PyBullet physics client (DIRECT by default, GUI optional).
"""

from __future__ import annotations

import logging
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pybullet

from shared.algorithms.simulation.urdf_patch import UrdfPatch, plan_patch, write_patched
from shared.core.c_output import silenced
from shared.core.errors import UrdfError
from shared.models.hands import HandKinematics
from shared.models.hands.collision import build_collision_model

log = logging.getLogger("handmap.simulation")


@dataclass(frozen=True)
class SimulationSettings:
    timestep: float = 1e-3  # [s] physics step
    position_gain: float = 0.3  # PyBullet positionGain (Kp, normalized)
    velocity_gain: float = 1.0  # PyBullet velocityGain (Kd, normalized)
    force_scale: float = 1.0  # motor force limit = scale * URDF effort [N m]
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m/s^2] in the hand frame; a mounted hand ignores it
    gui: bool = False
    self_collision: bool = True  # the hand's links collide with each other (see the module's docstring)


# Two fingertips touch when their collision shapes are this close or overlap [m].
TOUCH_DISTANCE = 1e-3
# Two links are in contact when they overlap deeper than this [m] (a finger resting on another overlaps by the
# solver's slop, ~0.05 mm: a contact too).
SELF_CONTACT_DEPTH = 0.0


class SelfContact(NamedTuple):
    """Two of the hand's own links in contact, other than a pinch's pair (the thumb's and a finger's distal
    links, which are meant to touch)."""

    link_a: str
    link_b: str
    depth: float  # [m] how deep they overlap (> 0)
    position: np.ndarray  # (3,) [m] the deepest point on link_a, hand frame


class Contact(NamedTuple):
    finger: str
    body: int  # PyBullet body id of the other object
    position: np.ndarray  # (3,) contact point on the finger, hand frame [m]
    normal_force: float  # [N]


class SimulatedHand:
    """A fixed-base hand whose root link sits at the origin, its hand frame giving the world axes."""

    def __init__(self, hand: HandKinematics, settings: SimulationSettings | None = None):
        self.hand = hand
        self.settings = settings or SimulationSettings()
        mode = pybullet.GUI if self.settings.gui else pybullet.DIRECT
        with silenced(1):
            self.client = pybullet.connect(mode)
        if self.client < 0:
            raise RuntimeError("PyBullet could not start a physics client")
        c = self.client
        frame = hand.config.frame
        # Place the root so that the hand frame is the world frame: world <- root = (root <- hand)^-1.
        r_t = frame.rotation.T
        base_pos = -r_t @ frame.origin
        base_orn = _quaternion(r_t)
        self._root_from_world = (frame.rotation, frame.origin)
        # Each fingertip point in its tip link: the link origin, or hand.toml's tip_offset / tip_rpy.
        self._tip_local = [(f.tip_offset or (0.0, 0.0, 0.0), _rpy_quaternion(f.tip_rpy)) for f in hand.config.fingers]
        self.patch = self._load(base_pos, base_orn)
        pybullet.setTimeStep(self.settings.timestep, physicsClientId=c)
        pybullet.setGravity(*self.settings.gravity, physicsClientId=c)

        by_name, link_by_child = {}, {}
        for i in range(pybullet.getNumJoints(self.body, physicsClientId=c)):
            info = pybullet.getJointInfo(self.body, i, physicsClientId=c)
            by_name[info[1].decode()] = i
            link_by_child[info[12].decode()] = i
        self.joint_ids = [by_name[n] for n in hand.full_joint_names]
        self.tip_links = [link_by_child[f.tip] for f in hand.config.fingers]
        # Links of each finger (for contacts): every link whose joint belongs to the finger, and its tip.
        self.finger_links: dict[str, set[int]] = {}
        for f in hand.config.fingers:
            links = {by_name[j] for j in f.joints} | {link_by_child[f.tip]}
            self.finger_links[f.name] = links
        self._link_finger = {link: f for f, links in self.finger_links.items() for link in links}
        # The link tree as PyBullet holds it: a link per URDF joint (fixed ones too), the URDF root as its base.
        self.root_link = pybullet.getBodyInfo(self.body, physicsClientId=c)[0].decode()
        infos = [pybullet.getJointInfo(self.body, i, physicsClientId=c) for i in range(len(by_name))]
        self.link_names = tuple(info[12].decode() for info in infos)  # PyBullet link index order
        self.link_parents = tuple(int(info[16]) for info in infos)  # each link's parent link index (-1: the root)
        self.root_pose = (tuple(base_pos.tolist()), tuple(base_orn))  # the root link in the hand frame [m], xyzw
        self._links = list(range(len(infos)))
        self.self_excluded: tuple[tuple[str, str], ...] = ()  # pairs of different fingers or the palm left out
        self._pinch_links: set[frozenset[int]] = set()  # the thumb's and a finger's distal links: a pinch's contact
        if self.settings.self_collision:
            self._filter_self_pairs(hand)
        names = hand.full_joint_names
        self._actuated_in_full = np.array([names.index(j) for j in hand.joint_names], dtype=np.intp)
        # [rad] the last command and the motors' target on its way there (see `command`), actuated joints; no
        # motor is set until the first command or reset
        self._setpoint = self.joint_positions()
        self._goal = self._setpoint.copy()
        efforts = [hand.urdf.joint(n).effort for n in hand.full_joint_names]
        self._forces = [self.settings.force_scale * e for e in efforts]
        for jid, name in zip(self.joint_ids, hand.full_joint_names):
            # PyBullet's default velocity motors would fight the position motors; the URDF's velocity limit caps
            # how far a joint can run into its (constraint-based, hence soft) limit in one step.
            pybullet.setJointMotorControl2(self.body, jid, pybullet.VELOCITY_CONTROL, force=0, physicsClientId=c)
            pybullet.changeDynamics(self.body, jid, maxJointVelocity=hand.urdf.joint(name).velocity, physicsClientId=c)
        self.object_names: dict[int, str] = {}
        self.reset(hand.neutral())

    def _load(self, base_pos: np.ndarray, base_orn: list[float]) -> UrdfPatch:
        """The URDF into PyBullet; if it lacks plausible inertials or fingertip collision shapes, a patched copy
        (shared/algorithms/simulation/urdf_patch.py) with one warning each, the user's file untouched."""
        urdf = Path(self.hand.config.urdf)
        try:
            root = ET.parse(urdf).getroot()
        except (OSError, ET.ParseError) as exc:
            raise UrdfError(f"{urdf}: cannot read it ({exc})") from None
        tips = {f.tip: local[0] for f, local in zip(self.hand.config.fingers, self._tip_local)}
        patch = plan_patch(urdf, tips, root)
        for message in patch.warnings(self.hand.name):
            log.warning(message)
        with tempfile.TemporaryDirectory(prefix="handmap-urdf-") as scratch:
            path = write_patched(urdf, patch, Path(scratch) / urdf.name, root) if patch else urdf
            try:
                with silenced(1, 2):
                    self.body = pybullet.loadURDF(
                        str(path),
                        basePosition=base_pos.tolist(),
                        baseOrientation=base_orn,
                        useFixedBase=True,
                        flags=self._flags(),
                        physicsClientId=self.client,
                    )
            except pybullet.error as exc:
                raise UrdfError(f"{urdf}: PyBullet cannot load it ({exc})") from None
        return patch

    def _flags(self) -> int:
        flags = pybullet.URDF_USE_INERTIA_FROM_FILE | pybullet.URDF_USE_IMPLICIT_CYLINDER
        if self.settings.self_collision:
            flags |= pybullet.URDF_USE_SELF_COLLISION | pybullet.URDF_USE_SELF_COLLISION_EXCLUDE_PARENT
        return flags

    def _filter_self_pairs(self, hand: HandKinematics) -> None:
        """Leave out of self-collision the pairs that overlap at the zero pose (see the module's docstring)."""
        c, body = self.client, self.body
        index = {name: i for i, name in enumerate(self.link_names)} | {self.root_link: -1}
        model = build_collision_model(hand)
        for link_a, link_b, pinch in model.link_pairs:
            if pinch >= 0:
                self._pinch_links.add(frozenset((index[link_a], index[link_b])))
        off = {frozenset((index[link_a], index[link_b])) for link_a, link_b, _ in model.excluded}
        full = hand.full_positions(hand.neutral())
        for jid, value in zip(self.joint_ids, full):
            pybullet.resetJointState(body, jid, float(value), 0.0, physicsClientId=c)
        with_shapes = [i for i in [-1, *self._links] if pybullet.getCollisionShapeData(body, i, physicsClientId=c)]
        parent = dict(enumerate(self.link_parents))
        finger_of = self._finger_of_links(hand, index)
        for n, a in enumerate(with_shapes):
            for b in with_shapes[n + 1 :]:
                if parent.get(b) == a or parent.get(a) == b:
                    continue  # URDF_USE_SELF_COLLISION_EXCLUDE_PARENT leaves them out
                if finger_of.get(a) is not None and finger_of.get(a) == finger_of.get(b):
                    off.add(frozenset((a, b)))
                    continue
                close = pybullet.getClosestPoints(body, body, 0.0, linkIndexA=a, linkIndexB=b, physicsClientId=c)
                if any(pt[8] < 0.0 for pt in close):
                    off.add(frozenset((a, b)))
        name = {i: n for n, i in index.items()}
        excluded = []
        for pair in sorted(off, key=sorted):
            first, second = sorted(pair)
            pybullet.setCollisionFilterPair(body, body, first, second, enableCollision=0, physicsClientId=c)
            if finger_of.get(first) is None or finger_of.get(first) != finger_of.get(second):
                excluded.append((name[first], name[second]))
        self.self_excluded = tuple(excluded)
        if excluded:
            log.info(
                "%s: self-collision off for %s (overlapping at the zero pose)",
                hand.name,
                ", ".join(f"{a}–{b}" for a, b in excluded),
            )

    def _finger_of_links(self, hand: HandKinematics, index: dict[str, int]) -> dict[int, str]:
        """PyBullet link index -> the finger whose first joint it hangs below (the palm's links are in none)."""
        first = {index[hand.urdf.joint(f.joints[0]).child]: f.name for f in hand.config.fingers}
        out: dict[int, str] = {}
        for link in self._links:
            up = link
            while up >= 0 and up not in first:
                up = self.link_parents[up]
            if up >= 0:
                out[link] = first[up]
        return out

    # --- state ---------------------------------------------------------------------------------------------

    def reset(self, q: np.ndarray) -> None:
        """Teleport every joint to the actuated pose `q` (coupled joints follow), at rest, and hold it."""
        q = self.hand.check(q).copy()
        for jid, value in zip(self.joint_ids, self.hand.full_positions(q)):
            pybullet.resetJointState(self.body, jid, float(value), 0.0, physicsClientId=self.client)
        self._goal, self._setpoint = q, q.copy()
        self._drive(q)

    def command(self, q: np.ndarray) -> None:
        """Move to the actuated pose `q` [rad]: the motors' setpoint runs there from where it is along the straight
        joint-space segment at the joints' top speeds (`HandKinematics.velocity_limits`), every joint arriving
        together, one setpoint a physics step.

        Why not `q` as the motors' target at once: a position motor given a step runs each joint at its own
        force-limited pace, so between two commands the fingers take a bent path through joint space that no
        check of the commands covers (driven at a camera's 30 commands a second, dlr_hit2's fingers meet 2.5 mm
        deep between commands each clear by the margin: tests/test_sim_motion.py). A robot's trajectory
        controller interpolates between its setpoints in the same way. The mapper's commands are already
        velocity-limited, so the setpoint reaches each one before the next comes: the interpolation adds no lag."""
        self._goal = self.hand.check(q).copy()

    def _advance(self) -> None:
        """One physics step's move of the setpoint towards the goal (see `command`); the motors set only when it
        moved."""
        remaining = self._goal - self._setpoint
        if not remaining.any():
            return
        time_left = float(np.max(np.abs(remaining) / self.hand.velocity_limits))  # [s] the slowest joint's
        if time_left <= self.settings.timestep:
            self._setpoint = self._goal.copy()
        else:
            self._setpoint = self._setpoint + remaining * (self.settings.timestep / time_left)
        self._drive(self._setpoint)

    def _drive(self, q: np.ndarray) -> None:
        """Position targets for the actuated joints `q` [rad]; coupled joints get their drivers' expansion."""
        full = self.hand.full_positions(q)
        n = len(self.joint_ids)
        pybullet.setJointMotorControlArray(
            self.body,
            self.joint_ids,
            pybullet.POSITION_CONTROL,
            targetPositions=full.tolist(),
            forces=self._forces,
            positionGains=[self.settings.position_gain] * n,
            velocityGains=[self.settings.velocity_gain] * n,
            physicsClientId=self.client,
        )

    def step(self, steps: int = 1) -> None:
        for _ in range(steps):
            self._advance()
            pybullet.stepSimulation(physicsClientId=self.client)

    def full_joint_positions(self) -> np.ndarray:
        states = pybullet.getJointStates(self.body, self.joint_ids, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def joint_positions(self) -> np.ndarray:
        """Actuated joint positions [rad] in the hand's canonical order."""
        full = self.full_joint_positions()
        return full[self._actuated_in_full]

    def tip_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(F, 3) positions [m] and (F, 4) quaternions (x, y, z, w) of the fingertip frames, hand frame."""
        states = pybullet.getLinkStates(
            self.body, self.tip_links, computeForwardKinematics=True, physicsClientId=self.client
        )
        pos = np.array([s[4] for s in states])
        quat = np.array([s[5] for s in states])
        for i, (offset, orn) in enumerate(self._tip_local):
            if offset != (0.0, 0.0, 0.0) or orn != _IDENTITY:
                p, q = pybullet.multiplyTransforms(pos[i], quat[i], offset, orn)
                pos[i], quat[i] = p, q
        return pos, quat

    def link_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(L, 3) positions [m] and (L, 4) quaternions (x, y, z, w) of every link frame (the URDF link origins,
        not the centres of mass), hand frame, in `link_names` order; the root link is at `root_pose`."""
        states = pybullet.getLinkStates(
            self.body, self._links, computeForwardKinematics=True, physicsClientId=self.client
        )
        return np.array([s[4] for s in states]), np.array([s[5] for s in states])

    def contacts(self) -> list[Contact]:
        """Contacts between the hand's fingers and other bodies (objects), with the finger they touch."""
        out = []
        for pt in pybullet.getContactPoints(bodyA=self.body, physicsClientId=self.client):
            other, link = pt[2], pt[3]
            if other == self.body or link not in self._link_finger:
                continue
            out.append(Contact(self._link_finger[link], other, np.array(pt[5]), float(pt[9])))
        return out

    def self_contacts(self) -> list[SelfContact]:
        """The hand's links in contact with each other after the last step, deeper than SELF_CONTACT_DEPTH, one per
        pair of links (its deepest point), a pinch's pair left out; deepest first."""
        deepest: dict[tuple[int, int], tuple[float, np.ndarray]] = {}
        for pt in pybullet.getContactPoints(bodyA=self.body, bodyB=self.body, physicsClientId=self.client):
            a, b, depth = pt[3], pt[4], -float(pt[8])
            if depth <= SELF_CONTACT_DEPTH or frozenset((a, b)) in self._pinch_links:
                continue
            key, on_first = (a, b) if a < b else (b, a), pt[5] if a < b else pt[6]
            if key not in deepest or depth > deepest[key][0]:
                deepest[key] = (depth, np.array(on_first))
        out = [SelfContact(self._link_name(a), self._link_name(b), d, p) for (a, b), (d, p) in deepest.items()]
        return sorted(out, key=lambda contact: -contact.depth)

    def _link_name(self, index: int) -> str:
        return self.root_link if index < 0 else self.link_names[index]

    def touching_fingers(self) -> list[tuple[str, str]]:
        """Pairs of fingers whose fingertip shapes touch (closer than TOUCH_DISTANCE)."""
        pairs = []
        names = self.hand.fingers
        for a in range(len(names)):
            for b in range(a + 1, len(names)):
                close = pybullet.getClosestPoints(
                    self.body,
                    self.body,
                    TOUCH_DISTANCE,
                    linkIndexA=self.tip_links[a],
                    linkIndexB=self.tip_links[b],
                    physicsClientId=self.client,
                )
                if close:
                    pairs.append((names[a], names[b]))
        return pairs

    def add_object(self, name: str, shape: str, position: np.ndarray, radius: float, length: float = 0.0) -> int:
        """A fixed sphere or cylinder (axis along the hand frame's x) at `position` [m] in the hand frame."""
        c = self.client
        if shape == "sphere":
            col = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=radius, physicsClientId=c)
            orn = [0.0, 0.0, 0.0, 1.0]
        elif shape == "cylinder":
            col = pybullet.createCollisionShape(pybullet.GEOM_CYLINDER, radius=radius, height=length, physicsClientId=c)
            orn = [0.0, 0.7071067811865476, 0.0, 0.7071067811865476]  # the shape's z axis onto the hand's x
        else:
            raise ValueError(f"object shape {shape!r}: expected sphere or cylinder")
        body = pybullet.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            basePosition=[float(v) for v in position],
            baseOrientation=orn,
            physicsClientId=c,
        )
        self.object_names[body] = name
        return body

    def remove_objects(self) -> None:
        for body in self.object_names:
            pybullet.removeBody(body, physicsClientId=self.client)
        self.object_names.clear()

    def close(self) -> None:
        if self.client >= 0:
            pybullet.disconnect(physicsClientId=self.client)
            self.client = -1

    def __enter__(self) -> SimulatedHand:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_IDENTITY = (0.0, 0.0, 0.0, 1.0)


def _rpy_quaternion(rpy: tuple[float, float, float] | None) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a URDF roll-pitch-yaw (None: identity)."""
    if rpy is None:
        return _IDENTITY
    from scipy.spatial.transform import Rotation

    return tuple(Rotation.from_euler("xyz", rpy).as_quat().tolist())


def _quaternion(r: np.ndarray) -> list[float]:
    """(x, y, z, w) quaternion of a rotation matrix."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(r).as_quat().tolist()
