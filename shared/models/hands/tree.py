"""A hand's kinematic tree as flat arrays, read off its Pinocchio model: what the compiled kernels
(`tree_kernel`, the IK's) evaluate in place of Pinocchio's Python bindings.

The per-frame path calls forward kinematics and Jacobians a few dozen times a frame, and through the bindings each
call costs microseconds of conversion for a few hundred floating-point operations. The model stays Pinocchio's:
these arrays are its joint placements, axes and frames, and `tests/test_tree_kernel.py` checks the kernels against
Pinocchio on every hand.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from shared.core.errors import UrdfError
from shared.models.hands import tree_kernel

if TYPE_CHECKING:
    from shared.models.hands.kinematics import HandKinematics


class Joints(NamedTuple):
    """A tree's joints in Pinocchio's order (0 the universe; parent before child), the arrays `tree_kernel`'s
    `forward` takes in this order (`*tree.joints`).

    Joint j turns about `axis[j]` by mult[j] · q[source[j]] + offset[j] (q the actuated vector in the hand's
    canonical order; a coupled joint names its driver), after the fixed placement (rotation[j], position[j]) in
    its parent's frame."""

    parent: np.ndarray  # (J,) int64, parent[0] = 0
    rotation: np.ndarray  # (J, 3, 3) placement in the parent joint's frame
    position: np.ndarray  # (J, 3) [m]
    axis: np.ndarray  # (J, 3) unit
    source: np.ndarray  # (J,) int64 actuated index moving the joint, −1 for the universe
    mult: np.ndarray  # (J,) [-]
    offset: np.ndarray  # (J,) [rad]


class TipFrames(NamedTuple):
    """The fingertip frames, in the hand's finger order: the arrays `tree_kernel`'s `tip_pose` takes in this order
    (`*tree.tips`)."""

    joint: np.ndarray  # (F,) int64 the joint each fingertip frame hangs on
    rotation: np.ndarray  # (F, 3, 3) the fingertip frame in that joint's frame
    position: np.ndarray  # (F, 3) [m] its origin in that joint's frame


class KinematicTree(NamedTuple):
    """A hand's joints and fingertip frames, everything in the URDF root link's frame, where Pinocchio computes.
    Two named parts because the kernels take them apart: forward kinematics and Jacobians the joints, the tip
    poses the tips."""

    joints: Joints
    tips: TipFrames


def is_kernel_array(a: np.ndarray, dtype: type = np.float64) -> bool:
    """Whether `a` is as the kernels' one compiled signature takes it: C-contiguous, writable, of `dtype`."""
    return a.dtype == dtype and a.flags.c_contiguous and a.flags.writeable


def kernel_array(a: np.ndarray) -> np.ndarray:
    """`a` as the kernels' one compiled signature takes it: C-contiguous float64, writable (Numba compiles a
    read-only or strided array as another signature, which a service would wait for mid-run). No copy when it
    already is (`np.require` costs ~5 µs a call, these checks ~0.3)."""
    if is_kernel_array(a):
        return a
    return np.array(a, dtype=np.float64)


class TipKinematics:
    """The fingertips' frames in the hand frame, compiled: the mapper's per-frame forward kinematics (the PH's
    tips for the gains and targets, the TH's at the joint map). Not thread-safe: it reuses its buffers, and the
    arrays it returns are new each call."""

    def __init__(self, hand: HandKinematics):
        self.tree = kinematic_tree(hand)
        frame = hand.config.frame
        self.hand_frame = (  # (root -> hand rotation (3, 3), hand-frame origin (3,) [m] in the root link's frame)
            np.ascontiguousarray(frame.rotation.T, dtype=float),
            np.asarray(frame.origin, dtype=float).copy(),
        )
        n = len(self.tree.joints.parent)
        self._o_rot, self._o_pos = np.empty((n, 3, 3)), np.empty((n, 3))
        self.n_tips = len(self.tree.tips.joint)

    def poses(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions (F, 3) [m], rotations (F, 3, 3)) of every fingertip at q (nq,) [rad], hand frame."""
        pos, rot = np.empty((self.n_tips, 3)), np.empty((self.n_tips, 3, 3))
        q = kernel_array(q)
        tree_kernel.hand_tip_poses(
            *self.tree.joints, *self.tree.tips, *self.hand_frame, q, self._o_rot, self._o_pos, rot, pos
        )
        return pos, rot


def kinematic_tree(hand: HandKinematics) -> KinematicTree:
    """The tree of `hand`'s Pinocchio model (held joints already fixed there, tip frames added)."""
    model, config = hand.model, hand.config
    index = {name: i for i, name in enumerate(hand.joint_names)}
    n = model.njoints
    parent = np.zeros(n, dtype=np.int64)
    rotation = np.zeros((n, 3, 3))
    rotation[0] = np.eye(3)
    position = np.zeros((n, 3))
    axis = np.zeros((n, 3))
    source = np.full(n, -1, dtype=np.int64)
    mult, offset = np.zeros(n), np.zeros(n)
    for j in range(1, n):
        name = model.names[j]
        placement = model.jointPlacements[j]
        parent[j] = model.parents[j]
        rotation[j], position[j] = placement.rotation, placement.translation
        axis[j] = hand.urdf.joint(name).axis
        driver, m, o = config.coupled.get(name, (name, 1.0, 0.0))
        if driver not in index:
            raise UrdfError(f"{config.urdf}: joint {name!r} is moved by {driver!r}, not an actuated joint")
        source[j], mult[j], offset[j] = index[driver], m, o
    tips = [model.frames[i] for i in hand.tip_ids]
    return KinematicTree(
        Joints(parent, rotation, position, axis, source, mult, offset),
        TipFrames(
            np.array([f.parentJoint for f in tips], dtype=np.int64),
            np.array([f.placement.rotation for f in tips]).reshape(len(tips), 3, 3),
            np.array([f.placement.translation for f in tips]).reshape(len(tips), 3),
        ),
    )
