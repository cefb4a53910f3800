"""Reference kinematics for the tests: the PH's digit chains (`shared.models.human.chains`) in numpy over all five
digits at once, with analytic Jacobians. The fit's trees (`digit_tree`) and Pinocchio are held to them."""

from __future__ import annotations

import math

import numpy as np

from shared.models.human.chains import N_DIGITS, N_JOINTS, ChainGeometry

# Cumulative sums over a digit's three links as one matmul: (x @ _TRI_T)[:, k] = x[:, 0] + ... + x[:, k].
_TRI_T = np.triu(np.ones((3, 3)))
# [k ≥ j]: flexion j (at the start of link j) moves point k.
_BELOW = np.tril(np.ones((3, 3)))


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
