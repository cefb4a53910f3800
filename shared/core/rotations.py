"""Quaternion helpers of the messages and the viewer (the per-frame blend is compiled: `hybrid_kernel.blend`)."""

from __future__ import annotations

import numpy as np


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


def _shepperd_table() -> tuple[np.ndarray, np.ndarray]:
    """(9, 16) and (16,): flattened rotation matrix @ table + offset = the 4 rows 4 c q of `quat_from_matrix`."""
    rows = [  # xyzw of 4 c q, for c = w, x, y, z: (coefficient, row, column) terms, and a constant
        [((1, 2, 1), (-1, 1, 2)), ((1, 0, 2), (-1, 2, 0)), ((1, 1, 0), (-1, 0, 1)), ((1, 0, 0), (1, 1, 1), (1, 2, 2))],
        [((1, 0, 0), (-1, 1, 1), (-1, 2, 2)), ((1, 0, 1), (1, 1, 0)), ((1, 0, 2), (1, 2, 0)), ((1, 2, 1), (-1, 1, 2))],
        [((1, 0, 1), (1, 1, 0)), ((-1, 0, 0), (1, 1, 1), (-1, 2, 2)), ((1, 1, 2), (1, 2, 1)), ((1, 0, 2), (-1, 2, 0))],
        [((1, 0, 2), (1, 2, 0)), ((1, 1, 2), (1, 2, 1)), ((-1, 0, 0), (-1, 1, 1), (1, 2, 2)), ((1, 1, 0), (-1, 0, 1))],
    ]
    table, offset = np.zeros((9, 16)), np.zeros(16)
    for k, row in enumerate(rows):
        for c, terms in enumerate(row):
            for coefficient, i, j in terms:
                table[3 * i + j, 4 * k + c] = coefficient
    offset[[3, 4, 9, 14]] = 1.0  # the diagonal entries: 1 ± r00 ± r11 ± r22
    return table, offset


_SHEPPERD, _SHEPPERD_OFFSET = _shepperd_table()


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """(N, 4) unit xyzw quaternions of (N, 3, 3) rotation matrices, by Shepperd's method: four rows, each q up to
    the scale 4c for c = w, x, y, z (one matrix product), and of each the row of the largest c (no division by a
    small number). A few numpy operations whatever N (SciPy's `Rotation.from_matrix` costs several times more)."""
    rows = (r.reshape(len(r), 9) @ _SHEPPERD + _SHEPPERD_OFFSET).reshape(len(r), 4, 4)
    best = rows[np.arange(len(r)), np.argmax(rows[:, [0, 1, 2, 3], [3, 0, 1, 2]], axis=1)]
    return best / np.linalg.norm(best, axis=1, keepdims=True)


def geodesic_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle [rad] of the rotation between rotation matrices a and b (..., 3, 3): acos((tr(aᵀb) − 1) / 2)."""
    cos = ((a * b).sum(axis=(-2, -1)) - 1.0) / 2.0
    return np.arccos(np.clip(cos, -1.0, 1.0))
