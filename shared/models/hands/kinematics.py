"""Forward kinematics and Jacobians of a hand's fingers, in its hand frame, on Pinocchio: the one module that does
either. `FrameKinematics` owns the conversion of a joint vector to Pinocchio's order, the forward-kinematics pass,
frame placements and Jacobians, and the change from the root link's frame to the hand frame; `HandKinematics`
(the hand's model, names, limits and frame) answers through one of them, and callers that read one pass in several
calls use others (`HandKinematics.frame_kinematics()`), each on its own `pinocchio.Data`. The mapper's per-frame
path runs compiled kernels on the same model instead (`shared/models/hands/tree.py`), tested against this module.

Joint vectors are *actuated* coordinates in the hand's canonical order: fingers in hand.toml order, each finger's
joints base to tip, coupled (mimic) joints left out — they follow their drivers, in Pinocchio (URDF mimic tags
read as mimic joints) as in the simulator (`full_positions`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from shared.core.c_output import silenced
from shared.core.errors import HandConfigError, JointVectorError, UrdfError
from shared.core.rotations import quat_from_matrix
from shared.models.hands.config import HandConfig, HandFrame
from shared.models.hands.urdf import UrdfInfo, read_urdf

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class FingerPoses(NamedTuple):
    """Poses of every finger, in the hand frame; row i is finger i of `HandKinematics.fingers`."""

    tip_position: np.ndarray  # (F, 3) [m]
    tip_rotation: np.ndarray  # (F, 3, 3) columns: tip x (outward), y, z (towards the pad)
    base_position: np.ndarray  # (F, 3) [m]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


def pinocchio_order(model: pin.Model, joint_names: tuple[str, ...]) -> np.ndarray:
    """(nq,) indices into Pinocchio's configuration vector of the joints `joint_names`: q_pin[order] = q."""
    return _readonly_int([model.joints[model.getJointId(j)].idx_q for j in joint_names])


class FrameKinematics:
    """Placements and Jacobians of a hand's frames at actuated joint vectors, on one `pinocchio.Data`.

    `root_poses(q, ids)` converts q (nq,) [rad] (the hand's canonical order) to Pinocchio's order, runs the forward
    kinematics and reads the frames `ids` (Pinocchio frame ids) in the URDF root link's frame, where Pinocchio
    computes; `root_jacobians` and `joint_origins` read that same pass; `poses` gives the fingertips in the hand
    frame. Jacobian columns are actuated joints (coupled joints folded into their drivers, as Pinocchio's mimic
    joints do). Not thread-safe: the `pinocchio.Data` holds the last pass, which the readers rely on.
    """

    def __init__(
        self, model: pin.Model, to_pin: np.ndarray, frame: HandFrame, tip_ids: list[int], data: pin.Data | None = None
    ):
        self.model = model
        self.data = model.createData() if data is None else data
        self.to_pin = to_pin  # (nq,) q_pin[to_pin] = q; also each actuated joint's Jacobian column
        self.tip_ids = list(tip_ids)  # the fingertips' frame ids, in finger order
        self.q_pin = np.zeros(model.nq)
        self.r_t = np.ascontiguousarray(frame.rotation.T)  # (3, 3) root -> hand rotation
        self.origin = np.asarray(frame.origin, dtype=float).copy()  # (3,) [m] hand-frame origin, root frame

    def root_poses(self, q: np.ndarray, ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """Positions (R, 3) [m] and rotations (R, 3, 3) of the frames `ids` at q (nq,) [rad], root link's frame."""
        self.q_pin[self.to_pin] = q
        pin.forwardKinematics(self.model, self.data, self.q_pin)
        return self.root_placements(ids)

    def root_placements(self, ids: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """As `root_poses`, at the configuration of the last `root_poses` call."""
        model, data, update = self.model, self.data, pin.updateFramePlacement
        h = np.array([update(model, data, i).homogeneous for i in ids])  # (R, 4, 4)
        return h[:, :3, 3], h[:, :3, :3]

    def joint_origins(self, joint_ids: list[int]) -> np.ndarray:
        """Origins (J, 3) [m] of the joints `joint_ids` (Pinocchio joint ids), root link's frame, at the
        configuration of the last `root_poses` call."""
        return np.array([self.data.oMi[j].translation for j in joint_ids])

    def root_jacobians(self, ids: list[int], columns: np.ndarray | None = None) -> np.ndarray:
        """Jacobians (R, 6, C) [m/rad; rad/rad] of the frames `ids`, root link's frame (rows 0-2 linear, 3-5
        angular, LOCAL_WORLD_ALIGNED at the frame's origin), at the configuration of the last `root_poses` call,
        which must have placed these frames. `columns`: Pinocchio's columns of the wanted joints, `to_pin[cols]`
        for the actuated joints `cols` (default: every actuated joint, C = nq)."""
        model, data = self.model, self.data
        pin.computeJointJacobians(model, data)  # on the forward-kinematics pass already done
        pick = self.to_pin if columns is None else columns
        return np.array([pin.getFrameJacobian(model, data, i, _LWA) for i in ids])[:, :, pick]

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (F, 3) [m], rotations (F, 3, 3)) of every fingertip at q (nq,) [rad], hand frame."""
        pos, rot = self.root_poses(q, self.tip_ids)
        return self.to_hand(pos), self.r_t @ rot

    def to_hand(self, points: np.ndarray) -> np.ndarray:
        """Points (..., 3) [m] from the root link's frame into the hand frame."""
        return (points - self.origin) @ self.r_t.T

    def jacobians_to_hand(self, jac: np.ndarray) -> np.ndarray:
        """Jacobians (R, 6, C) from the root link's frame into the hand frame (both the linear and angular rows)."""
        return (self.r_t @ jac.reshape(2 * len(jac), 3, -1)).reshape(len(jac), 6, -1)


class HandKinematics:
    """A hand's Pinocchio model with the hand config's names and frame.

    Not thread-safe: each instance owns one `pinocchio.Data` that every call reuses.
    """

    def __init__(self, config: HandConfig):
        self.config = config
        self.urdf: UrdfInfo = read_urdf(config.urdf)
        self._check_against_urdf()
        try:
            with silenced(1, 2):
                self.model = pin.buildModelFromUrdf(str(config.urdf), mimic=True)
            if config.held:
                self.model = _hold(self.model, config.held)
        except (RuntimeError, ValueError) as exc:
            raise UrdfError(f"{config.urdf}: Pinocchio cannot build a model ({exc})") from None
        for f in config.fingers:
            if f.tip_frame != f.tip:
                _add_tip_frame(self.model, f.tip_frame, self._frame_id(f.tip), f.tip_offset, f.tip_rpy)
        self.data = self.model.createData()

        self.fingers: tuple[str, ...] = config.finger_names
        actuated = [j for f in config.fingers for j in f.joints if j not in config.coupled]
        self.joint_names: tuple[str, ...] = tuple(actuated)
        self.nq = len(actuated)
        if self.model.nq != self.nq:
            raise UrdfError(
                f"{config.urdf}: Pinocchio sees {self.model.nq} actuated coordinates, hand.toml lists {self.nq}"
            )
        self.to_pin = pinocchio_order(self.model, self.joint_names)  # q_pin[to_pin] = q
        self.lower = _readonly(self.model.lowerPositionLimit[self.to_pin])
        self.upper = _readonly(self.model.upperPositionLimit[self.to_pin])

        index = {j: i for i, j in enumerate(actuated)}
        finger_index = {}
        for f in config.fingers:
            drivers = [config.coupled[j][0] if j in config.coupled else j for j in f.joints]
            finger_index[f.name] = _readonly_int(sorted({index[j] for j in drivers}))
        self.finger_joint_index: dict[str, np.ndarray] = finger_index  # actuated indices moving each finger

        self.tip_ids = [self._frame_id(f.tip_frame) for f in config.fingers]  # Pinocchio frame ids, finger order
        self._base_ids = [self._frame_id(f.base) for f in config.fingers]
        self._frames = FrameKinematics(self.model, self.to_pin, config.frame, self.tip_ids, self.data)

        # Full joint vector (every revolute joint, URDF order) from the actuated one, for the simulator.
        self.full_joint_names: tuple[str, ...] = tuple(j.name for j in self.urdf.movable)
        src, mult, off = [], [], []
        for name in self.full_joint_names:
            if name in config.held:  # held still: 0 * q[0] + its angle
                src.append(0)
                mult.append(0.0)
                off.append(config.held[name])
                continue
            driver, m, o = config.coupled.get(name, (name, 1.0, 0.0))
            src.append(index[driver])
            mult.append(m)
            off.append(o)
        self._full_src = np.array(src, dtype=np.intp)
        self._full_mult, self._full_off = np.array(mult), np.array(off)
        # [rad/s] each actuated joint's top speed: its URDF velocity limit, and that of each joint it drives
        # divided by the coupling's ratio (a coupled joint moves |m| times as fast as its driver); inf where the
        # URDF sets none (velocity="0").
        speeds = np.full(self.nq, np.inf)
        for name, i, m in zip(self.full_joint_names, src, mult):
            velocity = self.urdf.joint(name).velocity
            if m != 0.0 and velocity > 0.0:
                speeds[i] = min(speeds[i], velocity / abs(m))
        self.velocity_limits = _readonly(speeds)
        full_lower = np.array([self.urdf.joint(n).lower for n in self.full_joint_names])
        full_upper = np.array([self.urdf.joint(n).upper for n in self.full_joint_names])
        self.full_lower, self.full_upper = _readonly(full_lower), _readonly(full_upper)
        for q in (self.lower, self.upper):
            full = self.full_positions(q)
            bad = (full < full_lower - 1e-9) | (full > full_upper + 1e-9)
            if bad.any():
                names = [n for n, b in zip(self.full_joint_names, bad) if b]
                raise HandConfigError(
                    f"{config.folder}: coupled joint(s) {names} leave their URDF limits when their driver "
                    "moves within its own"
                )

    @property
    def name(self) -> str:
        return self.config.name

    def _frame_id(self, name: str) -> int:
        if not self.model.existFrame(name):
            raise HandConfigError(f"{self.config.folder / 'hand.toml'}: frame {name!r} is not in {self.config.urdf}")
        return self.model.getFrameId(name)

    def _check_against_urdf(self) -> None:
        cfg, urdf = self.config, self.urdf
        where = cfg.folder / "hand.toml"
        revolute = {j.name for j in urdf.movable}
        listed = [j for f in cfg.fingers for j in f.joints]
        for j in listed:
            if j not in revolute:
                raise HandConfigError(f"{where}: joint {j!r} is not a revolute joint of {cfg.urdf}")
        unlisted = sorted(revolute - set(listed) - set(cfg.held))
        if unlisted:
            raise HandConfigError(
                f"{where}: URDF joint(s) {unlisted} belong to no finger in hand.toml (list them in a finger, "
                "or hold them still under [held])"
            )
        for j, value in cfg.held.items():
            if j not in revolute:
                raise HandConfigError(f"{where}: [held] {j!r} is not a revolute joint of {cfg.urdf}")
            u = urdf.joint(j)
            if u.mimic or any(m.mimic and m.mimic.driver == j for m in urdf.joints):
                raise HandConfigError(f"{where}: [held] {j!r} is coupled by a <mimic> tag; it cannot be held")
            if not u.lower <= value <= u.upper:
                raise HandConfigError(f"{where}: [held] {j} = {value} is outside its limits [{u.lower}, {u.upper}]")
        for f in cfg.fingers:
            for frame in (f.tip, f.base):
                if frame not in urdf.links:
                    raise HandConfigError(f"{where}: finger {f.name!r} names frame {frame!r}, not a link of {cfg.urdf}")
        mimics = {j.name: (j.mimic.driver, j.mimic.multiplier, j.mimic.offset) for j in urdf.joints if j.mimic}
        if mimics != dict(cfg.coupled):
            raise HandConfigError(
                f"{where}: [coupled] {dict(cfg.coupled)} does not match the URDF's mimic tags {mimics}"
            )
        for joint, (driver, _, _) in mimics.items():
            if driver in mimics:
                raise UrdfError(f"{cfg.urdf}: joint {joint!r} mimics {driver!r}, itself a mimic joint")

    # --- joint vectors -------------------------------------------------------------------------------------

    def check(self, q: np.ndarray) -> np.ndarray:
        """`q` as a float array of the right length with finite values, or `JointVectorError`."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.nq,):
            raise JointVectorError(f"{self.name}: joint vector has shape {q.shape}, expected ({self.nq},)")
        if not np.all(np.isfinite(q)):
            bad = [self.joint_names[i] for i in np.flatnonzero(~np.isfinite(q))]
            raise JointVectorError(f"{self.name}: non-finite value for joint(s) {bad}")
        return q

    def clamp(self, q: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(q, self.lower), self.upper)

    def mid_range(self) -> np.ndarray:
        return (self.lower + self.upper) / 2

    def neutral(self) -> np.ndarray:
        """The zero pose clamped into the limits (q = 0 is outside them on some hands)."""
        return self.clamp(np.zeros(self.nq))

    def full_positions(self, q: np.ndarray) -> np.ndarray:
        """Every revolute joint's angle [rad], in `full_joint_names` order, coupled joints following drivers."""
        return self._full_mult * q[self._full_src] + self._full_off

    # --- kinematics ----------------------------------------------------------------------------------------

    def frame_kinematics(self) -> FrameKinematics:
        """A `FrameKinematics` of this hand on a `pinocchio.Data` of its own, for a caller that reads one pass in
        several calls (the IK: a pose evaluation, then the Jacobians of the same point) or runs beside others."""
        return FrameKinematics(self.model, self.to_pin, self.config.frame, self.tip_ids)

    def tip_positions(self, q: np.ndarray) -> np.ndarray:
        """(F, 3) fingertip positions in the hand frame [m]."""
        fk = self._frames
        return fk.to_hand(fk.root_poses(q, self.tip_ids)[0])

    def forward(self, q: np.ndarray) -> FingerPoses:
        """Tip poses and base positions of every finger, in the hand frame."""
        fk = self._frames
        pos, rot = fk.root_poses(q, self.tip_ids)
        base = fk.root_placements(self._base_ids)[0]
        return FingerPoses(fk.to_hand(pos), fk.r_t @ rot, fk.to_hand(base))

    def tip_jacobians(self, q: np.ndarray) -> np.ndarray:
        """(F, 6, nq) fingertip Jacobians in the hand frame: rows 0-2 linear [m/rad], 3-5 angular [rad/rad].

        Columns are the actuated joints in canonical order; coupled joints' motion is folded into their drivers.
        """
        fk = self._frames
        fk.root_poses(q, self.tip_ids)
        return fk.jacobians_to_hand(fk.root_jacobians(self.tip_ids))

    def chain_points(self, q: np.ndarray, finger: str) -> np.ndarray:
        """(n + 1, 3) [m] at q, root link's frame: the finger's n joint origins base to tip, then its fingertip."""
        fk = self._frames
        f = self.config.finger(finger)
        tip = fk.root_poses(q, [self.tip_ids[self.fingers.index(finger)]])[0]
        return np.vstack([fk.joint_origins([self.model.getJointId(j) for j in f.joints]), tip])


class LinkPoses:
    """Every URDF link's frame and the fingertips of a hand at joint vectors, in the hand frame, with quaternions:
    a hand's TF tree from its kinematics (the primary hand's; a simulator reads its links from PyBullet). The tree
    is described as `SimulatedHand` describes its own (`messages.transforms.LinkTree`): `link_names` every link but
    the root, in URDF joint order, `link_parents` indices into them (-1: the root link), `root_pose` the root link
    in the hand frame. One forward-kinematics pass a call, on a `pinocchio.Data` of its own."""

    def __init__(self, hand: HandKinematics):
        self.hand = hand
        self.root_link = hand.urdf.root_link
        self.link_names = tuple(j.child for j in hand.urdf.joints)  # a tree: each link but the root is one's child
        index = {name: i for i, name in enumerate(self.link_names)}
        self.link_parents = tuple(index.get(j.parent, -1) for j in hand.urdf.joints)
        self._fk = hand.frame_kinematics()
        body = pin.FrameType.BODY
        self._ids = list(hand.tip_ids) + [hand.model.getFrameId(name, body) for name in self.link_names]
        self._tips = len(hand.tip_ids)
        root_p = self._fk.to_hand(np.zeros(3))
        self.root_pose = (tuple(root_p.tolist()), tuple(quat_from_matrix(self._fk.r_t[None])[0].tolist()))

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """At q (nq,) [rad]: the fingertips' positions (F, 3) [m] and quaternions (F, 4), then every link's (L, 3),
        (L, 4) in `link_names` order; hand frame, x y z w."""
        fk = self._fk
        pos, rot = fk.root_poses(q, self._ids)
        p, r = fk.to_hand(pos), quat_from_matrix(fk.r_t @ rot)
        n = self._tips
        return p[:n], r[:n], p[n:], r[n:]


def _hold(model: pin.Model, held: Mapping[str, float]) -> pin.Model:
    """`model` with the joints `held` locked at their angles [rad]: they become fixed joints, their links stay."""
    q = pin.neutral(model)
    for name, value in held.items():
        q[model.joints[model.getJointId(name)].idx_q] = value
    return pin.buildReducedModel(model, [model.getJointId(name) for name in held], q)


def _add_tip_frame(
    model: pin.Model,
    name: str,
    link_frame: int,
    offset: tuple[float, float, float] | None,
    rpy: tuple[float, float, float] | None,
) -> None:
    """An operational frame `name` at `offset` [m], turned by `rpy` [rad], in the link frame `link_frame`."""
    link = model.frames[link_frame]
    local = pin.SE3(pin.rpy.rpyToMatrix(*(rpy or (0.0, 0.0, 0.0))), np.array(offset or (0.0, 0.0, 0.0), dtype=float))
    model.addFrame(pin.Frame(name, link.parentJoint, link_frame, link.placement * local, pin.FrameType.OP_FRAME))


def _readonly_int(values: list[int]) -> np.ndarray:
    a = np.array(values, dtype=np.intp)
    a.setflags(write=False)
    return a
