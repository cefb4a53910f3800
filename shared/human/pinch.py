"""Pinch preservation: thumb–finger contacts of the person become contacts of the paradigmatic hand (PH).

Trackers place fingertip points inside the finger, so a person's touching tips show a few millimetres apart, and
the PH driven by the person's joint angles has other bones and another palm, so its tips end up elsewhere (often
centimetres apart). After the angle fit, this stage moves the PH's thumb and the approaching finger (a small
damped least-squares IK on the PH's own tips, within its joint limits) so that the PH's thumb–finger distance is

    D = w(d) · D_natural,   w(d) = smoothstep((d − contact) / (far − contact)), clipped to [0, 1],

with d the person's tip distance and D_natural the PH's distance at the fitted angles: at d ≤ `contact` the PH
tips touch (D = 0), at d ≥ `far` (40 mm) nothing changes, in between D grows smoothly with d.
The tip-to-tip vector keeps its natural direction; the IK moves the joints as little as it can.

Calibration (per person, a few seconds): the person touches the thumb to each finger in turn, once, firmly.
`PinchCalibration.observe` takes every frame's person distances; `contact_distances()` gives each finger's
smallest distance plus a margin (3 mm), the contact distance for that person (fingers not pinched keep the
default, 10 mm for `mediapipe21`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shared.errors import ParameterError
from shared.human.chains import ChainGeometry, chain_points, chain_points_and_jacobian

FINGERS = ("index", "middle", "ring", "little")
DEFAULT_CONTACT = 0.010  # [m] for mediapipe21
DEFAULT_FAR = 0.040  # [m]


def pinch_weight(distance: np.ndarray, contact: np.ndarray, far: float) -> np.ndarray:
    """w(d) ∈ [0, 1]: 0 at or below `contact` [m], 1 at or above `far` [m], C¹ and increasing in between."""
    x = np.clip((distance - contact) / (far - contact), 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def contact_array(contact: float | np.ndarray, far: float) -> np.ndarray:
    """(4,) per-finger contact distances [m] from a scalar or a (4,) array, checked against `far`."""
    c = np.broadcast_to(np.asarray(contact, dtype=float), (4,)).copy()
    if not (np.isfinite(c).all() and (c >= 0).all() and (c < far).all()):
        raise ParameterError(f"contact_distance {c.tolist()} [m]: expected 0 ≤ contact < far ({far} m) per finger")
    return c


class PinchResult(NamedTuple):
    q: np.ndarray  # (20,) [rad] the PH joints after the stage
    ph_distance: np.ndarray  # (4,) [m] PH thumb-tip to finger-tip distance after the stage
    natural_distance: np.ndarray  # (4,) [m] the same at the fitted angles
    active: np.ndarray  # (4,) bool: fingers the stage moved (person distance below `far`)
    iterations: int


class PinchStage:
    """Moves the PH's thumb and approaching fingers to the distances `pinch_weight` prescribes.

    `geometry` is the PH's own (`chains.ph_geometry`); `lower`, `upper` (20,) [rad] its joint limits;
    `contact_poses` (4, 20) [rad] a PH pose per finger whose thumb tip touches that finger's tip
    (`shared.human.motions.contact_pose`). The IK starts from the fitted angles blended towards the contact pose
    by 1 − w(d): from a touch it starts at a known touch (the PH's thumb–little opposition has poor local minima
    near the open hand), from afar at the fitted angles, and it needs no state from earlier frames.
    """

    def __init__(
        self,
        geometry: ChainGeometry,
        lower: np.ndarray,
        upper: np.ndarray,
        contact_poses: np.ndarray,
        contact: float | np.ndarray = DEFAULT_CONTACT,
        far: float = DEFAULT_FAR,
        iterations: int = 10,
        tolerance: float = 0.0005,
        damping: float = 1e-6,
        max_step: float = 0.3,
    ):
        if not far > 0:
            raise ParameterError(f"far distance {far} m: expected > 0")
        self.geometry, self.lower, self.upper = geometry, lower, upper
        self.contact, self.far = contact_array(contact, far), far
        self.iterations, self.tolerance, self.damping, self.max_step = iterations, tolerance, damping, max_step
        self.contact_poses = np.asarray(contact_poses, dtype=float)  # (4, 20) [rad]
        if self.contact_poses.shape != (4, lower.size):
            raise ParameterError(f"contact poses: expected shape (4, {lower.size}), got {self.contact_poses.shape}")

    def apply(self, q: np.ndarray, human_distance: np.ndarray) -> PinchResult:
        """The stage on fitted PH joints `q` (20,) [rad] given the person's (4,) thumb–finger distances [m]."""
        tips = chain_points(q, self.geometry)[:, 2]
        vec = tips[1:] - tips[0]
        natural = np.sqrt((vec * vec).sum(axis=1))
        active = human_distance < self.far
        if not active.any():
            return PinchResult(q, natural, natural, active, 0)
        fingers = np.flatnonzero(active) + 1  # digit indices
        n = fingers.size
        weight = pinch_weight(human_distance, self.contact, self.far)
        target = (weight * natural)[active]
        direction = vec[active] / np.maximum(natural[active], 1e-9)[:, None]
        goal = target[:, None] * direction  # (n, 3) [m] wanted finger-tip minus thumb-tip
        cols = np.concatenate([np.arange(4), (4 * fingers[:, None] + np.arange(4)).ravel()])
        lo, hi = self.lower[cols], self.upper[cols]
        q = q.copy()
        closest = int(np.argmin(weight))  # the finger nearest its touch sets the thumb's start
        for f in fingers:
            pull = 1.0 - weight[f - 1]
            block = slice(4 * f, 4 * f + 4)
            q[block] += pull * (self.contact_poses[f - 1, block] - q[block])
        q[:4] += (1.0 - weight[closest]) * (self.contact_poses[closest, :4] - q[:4])
        points, jac = chain_points_and_jacobian(q, self.geometry)
        tips = points[:, 2]
        jm = np.zeros((3 * n, 4 + 4 * n))
        eye = self.damping * np.eye(4 + 4 * n)
        steps = 0
        for _ in range(self.iterations):
            err = (tips[fingers] - tips[0]) - goal
            if np.abs(err).max() < self.tolerance:
                break
            tip_j = jac[:, 2]  # (5, 3, 4) [m/rad]
            for i, f in enumerate(fingers):
                jm[3 * i : 3 * i + 3, :4] = -tip_j[0]
                jm[3 * i : 3 * i + 3, 4 + 4 * i : 8 + 4 * i] = tip_j[f]
            step = np.linalg.solve(jm.T @ jm + eye, -jm.T @ err.ravel())
            biggest = np.abs(step).max()
            if biggest > self.max_step:  # a trust region: far tips would otherwise overshoot
                step *= self.max_step / biggest
            q[cols] = np.clip(q[cols] + step, lo, hi)
            points, jac = chain_points_and_jacobian(q, self.geometry)
            tips = points[:, 2]
            steps += 1
        vec = tips[1:] - tips[0]
        return PinchResult(q, np.sqrt((vec * vec).sum(axis=1)), natural, active, steps)


class PinchCalibration:
    """Per-person contact distances from one deliberate pinch of each finger (see the module docstring)."""

    def __init__(self) -> None:
        self.smallest = np.full(4, np.inf)  # [m] per finger

    def observe(self, human_distance: np.ndarray) -> None:
        """Take one frame's person thumb–finger distances (4,) [m]."""
        np.minimum(self.smallest, human_distance, out=self.smallest)

    def contact_distances(
        self, margin: float = 0.003, default: float = DEFAULT_CONTACT, ceiling: float = 0.025
    ) -> np.ndarray:
        """(4,) [m]: each finger's smallest observed distance + `margin`, at most `ceiling`; `default` if unseen.

        A finger whose smallest distance stays above `ceiling` was not pinched: it keeps `default`.
        """
        c = self.smallest + margin
        return np.where(np.isfinite(self.smallest) & (c <= ceiling), c, default)
