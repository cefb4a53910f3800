"""Small symmetric positive definite solves, compiled: the damped least-squares steps of the mapper's IK and of
the fit's pinch stage (a Gram matrix plus a positive damping, at most a few dozen unknowns)."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shared.models.hands.tree_kernel import JIT

PIVOT_FLOOR = 1e-12  # [-] a failed Cholesky factorization retries with the diagonal raised by this × its largest


@njit(**JIT)
def cholesky_solve(h, b):
    """h⁻¹ b for a symmetric positive definite h (n, n), b (n, m). A pivot that is not positive (h is SPD by
    construction: a Gram matrix plus a positive damping, so only round-off or a non-finite input does this)
    restarts the factorization with the diagonal raised by `PIVOT_FLOOR` × its largest entry."""
    n = h.shape[0]
    low = np.zeros((n, n))
    shift = 0.0
    i = 0
    while i < n:
        restart = False
        for j in range(i + 1):
            s = h[i, j] + (shift if i == j else 0.0)
            for k in range(j):
                s -= low[i, k] * low[j, k]
            if i == j:
                if not s > 0.0:
                    restart = True
                    break
                low[i, i] = math.sqrt(s)
            else:
                low[i, j] = s / low[j, j]
        if restart:
            top = 0.0
            for d in range(n):
                top = max(top, abs(h[d, d]))
            shift = max(2.0 * shift, PIVOT_FLOOR * max(top, 1.0))
            i = 0
            continue
        i += 1
    # The substitutions row by row: each row update is an axpy over the right-hand sides, which the compiler
    # vectorizes without reordering any sum (no fast-math needed).
    x = b.copy()
    m = x.shape[1]
    for i in range(n):
        for k in range(i):
            f = low[i, k]
            for c in range(m):
                x[i, c] -= f * x[k, c]
        d = low[i, i]
        for c in range(m):
            x[i, c] /= d
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            f = low[k, i]
            for c in range(m):
                x[i, c] -= f * x[k, c]
        d = low[i, i]
        for c in range(m):
            x[i, c] /= d
    return x
