"""One-Euro filter (Casiez, Roussel, Vogel, CHI 2012) for tracker jitter, over any array of points or joints.

A first-order low-pass whose cutoff rises with speed: still hands get a low cutoff (`min_cutoff`, jitter
removed), moving hands a high one (`beta` × speed, little lag). Vectorized: one call filters a whole frame; with
`vector_axis` set, the speed is the norm over that axis (a keypoint's 3-D speed), so x, y, z of a point share one
cutoff. Knows no clock: the caller gives each frame's time.
"""

from __future__ import annotations

import math

import numpy as np

from shared.core.errors import ParameterError


class OneEuroFilter:
    """Filters a stream of equally shaped arrays; parameters in SI units.

    `min_cutoff` [Hz] the cutoff at rest; `beta` [s/m for points in m, s/rad for joints in rad] how fast the
    cutoff grows with speed; `d_cutoff` [Hz] the cutoff of the speed estimate.
    """

    def __init__(
        self, min_cutoff: float = 1.0, beta: float = 40.0, d_cutoff: float = 1.0, vector_axis: int | None = -1
    ):
        for name, value in (("min_cutoff", min_cutoff), ("d_cutoff", d_cutoff)):
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(f"One-Euro {name} {value} Hz: expected > 0")
        if not (math.isfinite(beta) and beta >= 0):
            raise ParameterError(f"One-Euro beta {beta}: expected ≥ 0")
        self.min_cutoff, self.beta, self.d_cutoff, self.vector_axis = min_cutoff, beta, d_cutoff, vector_axis
        self.reset()

    def reset(self) -> None:
        """Forget the past: the next sample passes through unchanged (after a gap or a new hand)."""
        self._x: np.ndarray | None = None
        self._dx: np.ndarray | None = None
        self._t: float | None = None

    def __call__(self, x: np.ndarray, t: float) -> np.ndarray:
        """The filtered value of sample `x` taken at time `t` [s]; a new array."""
        x = np.asarray(x, dtype=float)
        if self._x is None or self._t is None or x.shape != self._x.shape or not t > self._t:
            self._x, self._dx, self._t = x.copy(), np.zeros_like(x), t
            return x.copy()
        dt = t - self._t
        dx = (x - self._x) / dt
        self._dx += _alpha(self.d_cutoff, dt) * (dx - self._dx)
        speed = self._dx
        if self.vector_axis is not None:
            speed = np.sqrt((speed * speed).sum(axis=self.vector_axis, keepdims=True))
        cutoff = self.min_cutoff + self.beta * np.abs(speed)
        # α = 1 / (1 + τ/dt), τ = 1 / (2π f_c)
        alpha = 1.0 / (1.0 + 1.0 / (2 * math.pi * cutoff * dt))
        self._x = self._x + alpha * (x - self._x)
        self._t = t
        return self._x.copy()


def _alpha(cutoff: float, dt: float) -> float:
    return 1.0 / (1.0 + 1.0 / (2 * math.pi * cutoff * dt))
