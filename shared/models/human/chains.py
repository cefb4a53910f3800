"""The paradigmatic hand's joint structure: five digit chains, their bases and link lengths.

The fit evaluates these chains per frame as kinematic trees (`digit_tree`) through the mapper's compiled kernels
(`tree_kernel`, called from `shared.algorithms.fitting.fit_kernel`); the pinch stage runs on the PH's own kinematic
tree instead (`pinch_kernel`), which these chains match to ~3e-8 m; `tests/reference/chains.py` has the same
kinematics in numpy, which the tests hold both the trees and Pinocchio to.

Every digit of the PH (thumb, index, middle, ring, little; `HandKinematics` order) is the same chain: a base
point, a first joint about the palm normal z (finger ab/adduction, thumb CMC rotation: positive turns the digit
towards +x), then flexions about an axis in the palm plane (positive moves the digit towards +z, the way the palm
faces), links along the digit. The fingers flex three times; the thumb flexes twice (CMC, MCP) and its last
joint (IP) turns the distal link sideways, out of the flexion plane — as SynGrasp's model does (hands/paradigmatic
README). With azimuth a and cumulative flexion Φ the link direction is cos Φ·u + sin Φ·z, u = (sin a, cos a, 0);
the thumb's distal link is cos q_ip·d_2 + sin q_ip·h, h = (cos a, −sin a, 0).

A `ChainGeometry` holds the bases and link lengths: the PH's own (from its URDF) for the fit's PH tips, a
person's (measured from keypoints) for the fit. Coordinates are a hand/palm frame: x from little towards index,
y from wrist towards fingers, z = x × y.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shared.models.hands import HandKinematics

DIGITS = ("thumb", "index", "middle", "ring", "little")
N_DIGITS, N_JOINTS = 5, 4


class ChainGeometry(NamedTuple):
    """Bases and link lengths of the five digit chains, in a palm frame."""

    bases: np.ndarray  # (5, 3) [m] first joint of each digit (finger MCP, thumb CMC)
    lengths: np.ndarray  # (5, 3) [m] links base to tip (finger: proximal, middle, distal+tip; thumb: metacarpal,
    # proximal, distal+tip)


def ph_geometry(ph: HandKinematics) -> ChainGeometry:
    """The paradigmatic hand's own bases and link lengths [m], in its hand frame, read from its model.

    Bases are the fingers' base frames; lengths the distances between consecutive joints at q = 0 (the digits
    lie straight), the last one to the tip frame.
    """
    import pinocchio as pin

    if ph.fingers != DIGITS or ph.nq != N_DIGITS * N_JOINTS:
        raise ValueError(f"{ph.name}: not the paradigmatic hand's structure (fingers {ph.fingers}, nq {ph.nq})")
    q0 = np.zeros(ph.nq)
    poses = ph.forward(q0)
    frame = ph.config.frame
    pin.forwardKinematics(ph.model, ph.data, pin.neutral(ph.model))
    lengths = np.empty((N_DIGITS, 3))
    for c in range(N_DIGITS):
        names = ph.joint_names[c * N_JOINTS : (c + 1) * N_JOINTS]
        root = [ph.data.oMi[ph.model.getJointId(n)].translation for n in names]
        # The first two joints share the base point; joints 2 and 3 and the tip end the three links.
        pts = [(root[2] - frame.origin) @ frame.rotation, (root[3] - frame.origin) @ frame.rotation]
        chain = np.vstack([poses.base_position[c], *pts, poses.tip_position[c]])
        lengths[c] = np.linalg.norm(np.diff(chain, axis=0), axis=1)
    return ChainGeometry(poses.base_position.copy(), lengths)
