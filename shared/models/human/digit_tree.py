"""The person's hand as a `KinematicTree`: the five digit chains of `chains`, for the compiled kernels
(`tree_kernel`) that the mapper runs on the robot hands.

Digit c (thumb, index, middle, ring, little) has joints 4c+1 … 4c+4 (q indices 4c … 4c+3): the azimuth about −z
at its base point (positive turns the digit towards +x), then flexions about +x (positive towards +z, the way the
palm faces), each next joint at (0, l_k, 0) in the previous one's frame. The thumb's last joint (IP) turns the
distal link sideways instead, about −z of its frame (the normal of the flexion plane). Each digit's three points
after its base (finger PIP, DIP, tip; thumb MCP, IP, tip) are tip frames 3c, 3c+1, 3c+2: the origins of its third
and fourth joints and (0, l_3, 0) beyond the fourth. Everything is in the palm frame (the tree's root).

The geometry lives only in the arrays' rows, so the kernels take a person's calibration without a change of
signature: `set_geometry` rewrites the bases (`position` rows of the azimuth joints) and the lengths (the
`position` rows of the third and fourth joints, the tips' `position` rows) in place.
"""

from __future__ import annotations

import numpy as np

from shared.models.hands.tree import Joints, KinematicTree, TipFrames
from shared.models.human.chains import N_DIGITS, N_JOINTS, ChainGeometry

N_POINTS = 3  # tip frames per digit


def digit_tree(geometry: ChainGeometry) -> KinematicTree:
    """The tree of the five digit chains with `geometry`'s bases and lengths [m]."""
    n = 1 + N_DIGITS * N_JOINTS
    parent = np.zeros(n, dtype=np.int64)
    rotation = np.tile(np.eye(3), (n, 1, 1))
    axis = np.zeros((n, 3))
    source = np.full(n, -1, dtype=np.int64)
    for c in range(N_DIGITS):
        first = 1 + N_JOINTS * c
        for k in range(N_JOINTS):
            j = first + k
            parent[j] = 0 if k == 0 else j - 1
            source[j] = N_JOINTS * c + k
            axis[j] = (0.0, 0.0, -1.0) if k == 0 or (c == 0 and k == 3) else (1.0, 0.0, 0.0)
    n_tips = N_DIGITS * N_POINTS
    tip_joint = np.array([1 + N_JOINTS * c + k for c in range(N_DIGITS) for k in (2, 3, 3)], dtype=np.int64)
    tree = KinematicTree(
        Joints(parent, rotation, np.zeros((n, 3)), axis, source, np.ones(n), np.zeros(n)),
        TipFrames(tip_joint, np.tile(np.eye(3), (n_tips, 1, 1)), np.zeros((n_tips, 3))),
    )
    set_geometry(tree, geometry)
    return tree


def set_geometry(tree: KinematicTree, geometry: ChainGeometry) -> None:
    """Write `geometry`'s bases (5, 3) and lengths (5, 3) [m] into `tree` (a `digit_tree`), in place."""
    position, tip_position = tree.joints.position, tree.tips.position
    for c in range(N_DIGITS):
        first = 1 + N_JOINTS * c
        l1, l2, l3 = geometry.lengths[c]
        position[first] = geometry.bases[c]
        position[first + 2] = (0.0, l1, 0.0)
        position[first + 3] = (0.0, l2, 0.0)
        tip_position[N_POINTS * c + 2] = (0.0, l3, 0.0)
