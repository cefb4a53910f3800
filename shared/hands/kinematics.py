"""Forward kinematics and Jacobians of a hand's fingers, in its hand frame, on Pinocchio.

This is the mapper's hot path: the model and its data are built once; a call converts the joint vector to
Pinocchio's order with one fancy-index, runs Pinocchio, and rotates the results into the hand frame.

Joint vectors are *actuated* coordinates in the hand's canonical order: fingers in hand.toml order, each finger's
joints base to tip, coupled (mimic) joints left out — they follow their drivers, in Pinocchio (URDF mimic tags
read as mimic joints) as in the simulator (`full_positions`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from shared.errors import HandConfigError, JointVectorError, UrdfError
from shared.hands.config import HandConfig
from shared.hands.urdf import UrdfInfo, read_urdf
from shared.runtime.c_output import silenced


class FingerPoses(NamedTuple):
    """Poses of every finger, in the hand frame; row i is finger i of `HandKinematics.fingers`."""

    tip_position: np.ndarray  # (F, 3) [m]
    tip_rotation: np.ndarray  # (F, 3, 3) columns: tip x (outward), y, z (towards the pad)
    base_position: np.ndarray  # (F, 3) [m]


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=float)
    a.setflags(write=False)
    return a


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
        except (RuntimeError, ValueError) as exc:
            raise UrdfError(f"{config.urdf}: Pinocchio cannot build a model ({exc})") from None
        self.data = self.model.createData()

        self.fingers: tuple[str, ...] = config.finger_names
        actuated = [j for f in config.fingers for j in f.joints if j not in config.coupled]
        self.joint_names: tuple[str, ...] = tuple(actuated)
        self.nq = len(actuated)
        if self.model.nq != self.nq:
            raise UrdfError(
                f"{config.urdf}: Pinocchio sees {self.model.nq} actuated coordinates, hand.toml lists {self.nq}"
            )
        idx = [self.model.joints[self.model.getJointId(j)].idx_q for j in actuated]
        self._to_pin = np.array(idx, dtype=np.intp)  # q_pin[_to_pin] = q
        self.lower = _readonly(self.model.lowerPositionLimit[self._to_pin])
        self.upper = _readonly(self.model.upperPositionLimit[self._to_pin])
        self._q_pin = np.zeros(self.model.nq)

        index = {j: i for i, j in enumerate(actuated)}
        finger_index = {}
        for f in config.fingers:
            drivers = [config.coupled[j][0] if j in config.coupled else j for j in f.joints]
            finger_index[f.name] = _readonly_int(sorted({index[j] for j in drivers}))
        self.finger_joint_index: dict[str, np.ndarray] = finger_index  # actuated indices moving each finger

        self._tip_ids = [self._frame_id(f.tip) for f in config.fingers]
        self._base_ids = [self._frame_id(f.base) for f in config.fingers]
        frame = config.frame
        self._r_t = np.ascontiguousarray(frame.rotation.T)  # root -> hand rotation
        self._origin = frame.origin.copy()

        # Full joint vector (every revolute joint, URDF order) from the actuated one, for the simulator.
        self.full_joint_names: tuple[str, ...] = tuple(j.name for j in self.urdf.movable)
        src, mult, off = [], [], []
        for name in self.full_joint_names:
            driver, m, o = config.coupled.get(name, (name, 1.0, 0.0))
            src.append(index[driver])
            mult.append(m)
            off.append(o)
        self._full_src = np.array(src, dtype=np.intp)
        self._full_mult, self._full_off = np.array(mult), np.array(off)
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
        unlisted = sorted(revolute - set(listed))
        if unlisted:
            raise HandConfigError(f"{where}: URDF joint(s) {unlisted} belong to no finger in hand.toml")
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

    def _run(self, q: np.ndarray) -> None:
        self._q_pin[self._to_pin] = q
        pin.forwardKinematics(self.model, self.data, self._q_pin)

    def tip_positions(self, q: np.ndarray) -> np.ndarray:
        """(F, 3) fingertip positions in the hand frame [m]."""
        self._run(q)
        out = np.empty((len(self._tip_ids), 3))
        for i, fid in enumerate(self._tip_ids):
            out[i] = pin.updateFramePlacement(self.model, self.data, fid).translation
        return (out - self._origin) @ self._r_t.T

    def forward(self, q: np.ndarray) -> FingerPoses:
        """Tip poses and base positions of every finger, in the hand frame."""
        self._run(q)
        n = len(self._tip_ids)
        pos, rot, base = np.empty((n, 3)), np.empty((n, 3, 3)), np.empty((n, 3))
        for i, (tid, bid) in enumerate(zip(self._tip_ids, self._base_ids)):
            placement = pin.updateFramePlacement(self.model, self.data, tid)
            pos[i], rot[i] = placement.translation, placement.rotation
            base[i] = pin.updateFramePlacement(self.model, self.data, bid).translation
        r_t = self._r_t
        return FingerPoses((pos - self._origin) @ r_t.T, r_t @ rot, (base - self._origin) @ r_t.T)

    def tip_poses_and_jacobians(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Tip positions (F, 3) [m], rotations (F, 3, 3) and Jacobians (F, 6, nq), hand frame, in one pass."""
        jac = self.tip_jacobians(q)  # leaves the tip placements updated
        n = len(self._tip_ids)
        pos, rot = np.empty((n, 3)), np.empty((n, 3, 3))
        for i, fid in enumerate(self._tip_ids):
            placement = self.data.oMf[fid]
            pos[i], rot[i] = placement.translation, placement.rotation
        r_t = self._r_t
        return (pos - self._origin) @ r_t.T, r_t @ rot, jac

    def tip_jacobians(self, q: np.ndarray) -> np.ndarray:
        """(F, 6, nq) fingertip Jacobians in the hand frame: rows 0-2 linear [m/rad], 3-5 angular [rad/rad].

        Columns are the actuated joints in canonical order; coupled joints' motion is folded into their drivers.
        """
        self._q_pin[self._to_pin] = q
        pin.computeJointJacobians(self.model, self.data, self._q_pin)
        n = len(self._tip_ids)
        out = np.empty((n, 6, self.nq))
        frame = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i, fid in enumerate(self._tip_ids):
            pin.updateFramePlacement(self.model, self.data, fid)
            out[i] = pin.getFrameJacobian(self.model, self.data, fid, frame)[:, self._to_pin]
        out[:, :3] = np.einsum("ij,fjk->fik", self._r_t, out[:, :3])
        out[:, 3:] = np.einsum("ij,fjk->fik", self._r_t, out[:, 3:])
        return out


def _readonly_int(values: list[int]) -> np.ndarray:
    a = np.array(values, dtype=np.intp)
    a.setflags(write=False)
    return a
