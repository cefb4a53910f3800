"""The digit chains of `chains` as `KinematicTree`s, one per digit, for the compiled kernels (`tree_kernel`) that
the mapper runs on the robot hands: the fit's forward kinematics and Jacobians (`fit_kernel`).

A chain is its own tree, five joints and three tip frames, so that a kernel call on one digit computes that
digit's four joints only (the fit steps one digit at a time; a tree of all five would compute twenty a call).
Chain i is a thumb when i % 5 == 0 (the PH's digit order: thumb, index, middle, ring, little). Joint 1 is the
azimuth about −z at the base point (positive turns the digit towards +x), joints 2…4 flexions about +x (positive
towards +z, the way the palm faces), each next joint at (0, l_k, 0) in the previous one's frame; the thumb's last
joint (IP) turns the distal link sideways instead, about −z of its frame (the normal of the flexion plane). The
digit's three points after its base (finger PIP, DIP, tip; thumb MCP, IP, tip) are tips 0, 1, 2: the origins of
joints 3 and 4 and (0, l_3, 0) beyond joint 4. Joint k of a chain is q index k − 1 of the digit's four.

The trees are stacked: every array has a leading chain axis (`trees.joints.position[i]` is chain i's), and a
kernel takes chain i's rows. The geometry lives only in the `position` rows, so the kernels take a person's
calibration without a change of signature: `set_geometry` rewrites them in place.
"""

from __future__ import annotations

import numpy as np

from shared.models.hands.tree import Joints, KinematicTree, TipFrames
from shared.models.human.chains import N_DIGITS, N_JOINTS, ChainGeometry

N_POINTS = 3  # tip frames per chain
CHAIN_JOINTS = 1 + N_JOINTS  # the universe, then the digit's joints
_PARENT = np.arange(-1, N_JOINTS, dtype=np.int64).clip(0)  # (0, 0, 1, 2, 3)
_TIP_JOINT = np.array([3, 4, 4], dtype=np.int64)


def digit_trees(geometry: ChainGeometry) -> KinematicTree:
    """The stacked trees of the chains with `geometry`'s bases (n, 3) and lengths (n, 3) [m], n a multiple of 5."""
    n = len(geometry.bases)
    if n % N_DIGITS or geometry.lengths.shape != (n, 3):
        raise ValueError(f"digit_trees: {n} bases, lengths {geometry.lengths.shape}: expected 5k rows of 3")
    axis = np.zeros((n, CHAIN_JOINTS, 3))
    axis[:, 1] = (0.0, 0.0, -1.0)
    axis[:, 2:] = (1.0, 0.0, 0.0)
    axis[::N_DIGITS, 4] = (0.0, 0.0, -1.0)  # the thumb's IP
    trees = KinematicTree(
        Joints(
            np.tile(_PARENT, (n, 1)),
            np.tile(np.eye(3), (n, CHAIN_JOINTS, 1, 1)),
            np.zeros((n, CHAIN_JOINTS, 3)),
            axis,
            np.tile(np.arange(-1, N_JOINTS, dtype=np.int64), (n, 1)),
            np.ones((n, CHAIN_JOINTS)),
            np.zeros((n, CHAIN_JOINTS)),
        ),
        TipFrames(np.tile(_TIP_JOINT, (n, 1)), np.tile(np.eye(3), (n, N_POINTS, 1, 1)), np.zeros((n, N_POINTS, 3))),
    )
    set_geometry(trees, geometry)
    return trees


def set_geometry(trees: KinematicTree, geometry: ChainGeometry, first: int = 0) -> None:
    """Write `geometry`'s bases and lengths (k, 3) [m] into chains first … first + k − 1 of `trees`, in place
    (the kernels' arrays stay the same objects)."""
    k = len(geometry.bases)
    chains = slice(first, first + k)
    position = trees.joints.position
    position[chains, 1] = geometry.bases
    position[chains, 3, 1] = geometry.lengths[:, 0]
    position[chains, 4, 1] = geometry.lengths[:, 1]
    trees.tips.position[chains, 2, 1] = geometry.lengths[:, 2]
