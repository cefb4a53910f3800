"""Batched rotation-matrix logarithm and exponential, for orientation errors and blends in the per-frame path."""

from __future__ import annotations

import numpy as np


def log(r: np.ndarray) -> np.ndarray:
    """(..., 3) rotation vectors of rotation matrices (..., 3, 3) [rad]."""
    cos = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    vee = np.stack([r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1)
    sin = np.sin(angle)
    small = sin < 1e-6
    scale = np.where(small, 0.5, angle / (2.0 * np.where(small, 1.0, sin)))
    out = vee * scale[..., None]
    near_pi = small & (cos < 0)
    if np.any(near_pi):  # angle ≈ π: the axis from the symmetric part
        sym = (r[near_pi] + np.eye(3)) / 2.0
        axis = sym[np.arange(len(sym)), :, np.argmax(np.diagonal(sym, axis1=-2, axis2=-1), axis=-1)]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        out[near_pi] = axis * angle[near_pi][..., None]
    return out


def exp(w: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of rotation vectors (..., 3) (Rodrigues)."""
    angle = np.linalg.norm(w, axis=-1)
    safe = np.where(angle < 1e-12, 1.0, angle)
    k = w / safe[..., None]
    kx = np.zeros((*w.shape[:-1], 3, 3))
    kx[..., 0, 1], kx[..., 0, 2], kx[..., 1, 2] = -k[..., 2], k[..., 1], -k[..., 0]
    kx[..., 1, 0], kx[..., 2, 0], kx[..., 2, 1] = k[..., 2], -k[..., 1], k[..., 0]
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * kx + (1.0 - c) * (kx @ kx)


def blend(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Geodesic interpolation from a (t = 0) to b (t = 1), batched over (F, 3, 3) with t (F,)."""
    rel = log(np.swapaxes(a, -1, -2) @ b)
    return a @ exp(rel * t[..., None])
