"""A target hand in PyBullet: position-controlled joints, coupled joints driven like their drivers, fingertip
poses and per-finger contacts, all in the hand's own frame and joint order.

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

log = logging.getLogger("handmap.simulation")


@dataclass(frozen=True)
class SimulationSettings:
    timestep: float = 1e-3  # [s] physics step
    position_gain: float = 0.3  # PyBullet positionGain (Kp, normalized)
    velocity_gain: float = 1.0  # PyBullet velocityGain (Kd, normalized)
    force_scale: float = 1.0  # motor force limit = scale * URDF effort [N m]
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [m/s^2] in the hand frame; a mounted hand ignores it
    gui: bool = False


# Two fingertips touch when their collision shapes are this close or overlap [m].
TOUCH_DISTANCE = 1e-3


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
        names = hand.full_joint_names
        self._actuated_in_full = np.array([names.index(j) for j in hand.joint_names], dtype=np.intp)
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
                        flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                        physicsClientId=self.client,
                    )
            except pybullet.error as exc:
                raise UrdfError(f"{urdf}: PyBullet cannot load it ({exc})") from None
        return patch

    # --- state ---------------------------------------------------------------------------------------------

    def reset(self, q: np.ndarray) -> None:
        """Teleport every joint to the actuated pose `q` (coupled joints follow), at rest, and hold it."""
        full = self.hand.full_positions(self.hand.check(q))
        for jid, value in zip(self.joint_ids, full):
            pybullet.resetJointState(self.body, jid, float(value), 0.0, physicsClientId=self.client)
        self.command(q)

    def command(self, q: np.ndarray) -> None:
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

    def touching_fingers(self) -> list[tuple[str, str]]:
        """Pairs of fingers whose fingertip shapes touch (closer than TOUCH_DISTANCE; self-collision is off)."""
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
