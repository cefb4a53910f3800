"""Reference Gauss–Newton fit for the tests: `fit_kernel`'s per-digit steps in numpy on the reference chains
(`chains`), written from the algorithm's description (`fit_kernel._fit_finger`, `_fit_thumb`, `limited_step`),
not from the kernel's arithmetic."""

from __future__ import annotations

import math

import numpy as np

from shared.models.human.chains import N_DIGITS, ChainGeometry
from shared.models.human.layouts import DIGIT_POINTS
from tests.reference.chains import chain_points_and_jacobian


def _limited(q: np.ndarray, step: np.ndarray, m: np.ndarray, g: np.ndarray, lo, hi, cols: list[int]) -> np.ndarray:
    """q − step over `cols` within [lo, hi]: the joints it pushes past a limit held there, the others re-solved."""
    new = q - step
    held = [k for k in cols if not lo[k] <= new[k] <= hi[k]]
    if not held:
        return new
    d = np.zeros_like(q)
    for k in held:
        d[k] = q[k] - (lo[k] if new[k] < lo[k] else hi[k])
    free = [k for k in cols if k not in held]
    if free:
        d[free] = np.linalg.solve(m[np.ix_(free, free)], (g - m @ d)[free])
    out = q.copy()
    out[cols] = np.clip(q[cols] - d[cols], lo[cols], hi[cols])
    return out


def reference_fit(
    q: np.ndarray, palm: np.ndarray, lengths: np.ndarray, lower, upper, iterations: int, damping: float
) -> np.ndarray:
    """The fit of every digit from joints q (20,) [rad] to palm-frame keypoints (21, 3) [m] with link lengths
    (5, 3) [m]: per finger the exact azimuth then a damped Gauss–Newton step of the flexions in its plane, the
    azimuth once more at the end; the thumb damped Gauss–Newton steps of all four joints; within the limits."""
    q = np.array(q, dtype=float)
    geometry = ChainGeometry(palm[DIGIT_POINTS[:, 0]], np.asarray(lengths))
    targets = palm[DIGIT_POINTS[:, 1:]]  # (5, 3, 3)
    for c in range(N_DIGITS):
        j = slice(4 * c, 4 * c + 4)
        lo, hi = np.asarray(lower)[j], np.asarray(upper)[j]
        base = geometry.bases[c]
        for it in range(iterations + (c > 0)):
            points, jac = chain_points_and_jacobian(q, geometry)
            p, jc, t = points[c] - base, jac[c], targets[c] - base
            if c == 0:
                m = np.einsum("kdi,kdj->ij", jc, jc) + damping * np.eye(4)
                g = np.einsum("kdi,kd->i", jc, p - t)
                q[j] = _limited(q[j], np.linalg.solve(m, g), m, g, lo, hi, [0, 1, 2, 3])
                continue
            u = np.array([math.sin(q[4 * c]), math.cos(q[4 * c]), 0.0])
            rho = p @ u
            s = rho @ t[:, :2]
            if s @ s > 1e-12:
                q[4 * c] = min(max(math.atan2(s[0], s[1]), lo[0]), hi[0])
            if it == iterations:
                break
            u_new = np.array([math.sin(q[4 * c]), math.cos(q[4 * c]), 0.0])
            e = np.concatenate([rho - t @ u_new, p[:, 2] - t[:, 2]])  # (along ×3, height ×3)
            cols = np.concatenate([jc[:, :, 1:].transpose(0, 2, 1) @ u, jc[:, 2, 1:]])  # (6, 3)
            m = np.zeros((4, 4))
            g = np.zeros(4)
            m[1:, 1:] = cols.T @ cols + damping * np.eye(3)
            g[1:] = cols.T @ e
            step = np.zeros(4)
            step[1:] = np.linalg.solve(m[1:, 1:], g[1:])
            q[j] = _limited(q[j], step, m, g, lo, hi, [1, 2, 3])
    return q
