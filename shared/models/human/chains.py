"""The paradigmatic hand's joint structure as closed-form kinematics over all five digits at once.

The fit and the pinch stage evaluate this per frame, hundreds of times a second, so it is plain numpy over
arrays of shape (5, ...) with analytic Jacobians: no Pinocchio call and no Python loop over fingers.

Every digit of the PH (thumb, index, middle, ring, little; `HandKinematics` order) is the same chain: a base
point, a first joint about the palm normal z (finger ab/adduction, thumb CMC rotation: positive turns the digit
towards +x), then flexions about an axis in the palm plane (positive moves the digit towards +z, the way the palm
faces), links along the digit. The fingers flex three times; the thumb flexes twice (CMC, MCP) and its last
joint (IP) turns the distal link sideways, out of the flexion plane — as SynGrasp's model does (hands/paradigmatic
README). With azimuth a and cumulative flexion Φ the link direction is cos Φ·u + sin Φ·z, u = (sin a, cos a, 0);
the thumb's distal link is cos q_ip·d_2 + sin q_ip·h, h = (cos a, −sin a, 0).

A `ChainGeometry` holds the bases and link lengths: the PH's own (from its URDF) for the pinch stage, a
person's (measured from keypoints) for the fit. Coordinates are a hand/palm frame: x from little towards index,
y from wrist towards fingers, z = x × y.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from shared.models.hands import HandKinematics

DIGITS = ("thumb", "index", "middle", "ring", "little")
N_DIGITS, N_JOINTS = 5, 4

# Cumulative sums over a digit's three links as one matmul: (x @ _TRI_T)[:, k] = x[:, 0] + ... + x[:, k].
_TRI_T = np.triu(np.ones((3, 3)))
# [k ≥ j]: flexion j (at the start of link j) moves point k.
_BELOW = np.tril(np.ones((3, 3)))


class ChainGeometry(NamedTuple):
    """Bases and link lengths of the five digit chains, in a palm frame."""

    bases: np.ndarray  # (5, 3) [m] first joint of each digit (finger MCP, thumb CMC)
    lengths: np.ndarray  # (5, 3) [m] links base to tip (finger: proximal, middle, distal+tip; thumb: metacarpal,
    # proximal, distal+tip)


def chain_points(q: np.ndarray, geometry: ChainGeometry) -> np.ndarray:
    """(5, 3, 3) [m] the three points after each digit's base (finger PIP, DIP, tip; thumb MCP, IP, tip).

    `q` is the PH joint vector (20,) [rad] in canonical order (or (5, 4)).
    """
    rel = _relative(q.reshape(N_DIGITS, N_JOINTS), geometry.lengths)[0]
    rel += geometry.bases[:, None, :]
    return rel


def chain_points_and_jacobian(q: np.ndarray, geometry: ChainGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Points (5, 3, 3) [m] as `chain_points`, and their Jacobian (5, 3, 3, 4) [m/rad] over each digit's joints.

    jac[c, k, :, j] = ∂ point k of digit c / ∂ joint j of digit c; digits do not share joints. Written out by
    hand (a joint turns the points after it about its axis through its pivot), in complex numbers for the digit
    plane, to keep the numpy calls few: at this size each call costs more than its arithmetic.
    """
    rel, rho, zz, sa, ca, extra = _relative(q.reshape(N_DIGITS, N_JOINTS), geometry.lengths)
    jac = np.zeros((N_DIGITS, 3, 3, N_JOINTS))
    jac[:, :, 0, 0] = rel[..., 1]  # the azimuth turns about −z through the base
    np.negative(rel[..., 0], out=jac[:, :, 1, 0])
    pivot = np.zeros((N_DIGITS, 2, 3))  # (along, height) of each flexion's pivot: base, point 1, point 2
    pivot[:, 0, 1:] = rho[:, :2]
    pivot[:, 1, 1:] = zz[:, :2]
    # Turning by +1 rad in the digit plane: d(along) = −(height − pivot height), d(height) = along − pivot along.
    d_along = (pivot[:, None, 1, :] - zz[:, :, None]) * _BELOW  # (5, 3 points, 3 flexions)
    np.multiply((rho[:, :, None] - pivot[:, None, 0, :]), _BELOW, out=jac[:, :, 2, 1:])
    np.multiply(d_along, sa[:, None, None], out=jac[:, :, 0, 1:])
    np.multiply(d_along, ca[:, None, None], out=jac[:, :, 1, 1:])
    # Thumb IP: turns the distal link sideways (towards h) about an axis in the digit plane.
    s3, c3, c2, s2, l3, sa0, ca0 = extra
    dr, side = -l3 * s3 * c2, l3 * c3
    jac[0, 2, :, 3] = (dr * sa0 + side * ca0, dr * ca0 - side * sa0, -l3 * s3 * s2)
    rel += geometry.bases[:, None, :]
    return rel, jac


def _relative(q4: np.ndarray, lengths: np.ndarray):
    """Points relative to each digit's base (5, 3, 3) [m], and the terms the Jacobian reuses."""
    a = q4[:, 0]
    sa, ca = np.sin(a), np.cos(a)
    phi = q4[:, 1:] @ _TRI_T
    t3 = float(q4[0, 3])
    s3, c3 = math.sin(t3), math.cos(t3)
    phi[0, 2] = phi[0, 1]  # the thumb's last joint does not flex
    cos_phi, sin_phi = np.cos(phi), np.sin(phi)
    eff = lengths.copy()
    l3 = float(lengths[0, 2])
    eff[0, 2] = l3 * c3  # the thumb's distal link, projected on its flexion plane
    rho = (eff * cos_phi) @ _TRI_T  # (5, 3) distance along u of each point
    zz = (eff * sin_phi) @ _TRI_T  # (5, 3) height of each point
    rel = np.empty((N_DIGITS, 3, 3))
    np.multiply(rho, sa[:, None], out=rel[..., 0])
    np.multiply(rho, ca[:, None], out=rel[..., 1])
    rel[..., 2] = zz
    side = l3 * s3
    sa0, ca0 = float(sa[0]), float(ca[0])
    rel[0, 2, 0] += side * ca0
    rel[0, 2, 1] -= side * sa0
    return rel, rho, zz, sa, ca, (s3, c3, float(cos_phi[0, 1]), float(sin_phi[0, 1]), l3, sa0, ca0)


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
