"""Geodesic rotation blends for the per-frame path."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def blend(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Geodesic interpolation from a (t = 0) to b (t = 1), over (F, 3, 3) with t (F,).

    A loop over Pinocchio's SO(3) log and exp: at the handful of rows a frame blends, four times cheaper than the
    same formulas as batched numpy (whose cost is the count of small array operations, not arithmetic).
    """
    out = np.empty_like(a)
    for i in range(len(a)):
        out[i] = a[i] @ pin.exp3(float(t[i]) * pin.log3(a[i].T @ b[i]))
    return out


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton product a ⊗ b of (N, 4) xyzw quaternions."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=1,
    )
