"""Pinch preservation: thumb–finger contacts of the person become contacts of the paradigmatic hand (PH).

Trackers place fingertip points inside the finger, so a person's touching tips show a few millimetres apart, and
the PH driven by the person's joint angles has other bones and another palm, so its tips end up elsewhere (often
centimetres apart). After the angle fit, this stage moves the PH's thumb and the approaching finger (a small
damped least-squares IK on the PH's own tips, within its joint limits) so that the PH's thumb–finger distance is

    D = w(d) · D_natural,   w(d) = (d − contact) / (far − contact), clipped to [0, 1],

with d the person's tip distance and D_natural the PH's distance at the fitted angles: at d ≤ `contact` the PH
tips touch (D = 0), at d ≥ `far` (40 mm) nothing changes, in between D runs linearly in d from 0 to the natural
distance. (A smoothstep w, flat at both ends, made a 15 mm approach of the clip's index a 4 mm PH gap, one that
reads as closed; the linear w keeps near-touches visibly open, and D ≈ d − contact where D_natural ≈ far − contact.)
The tip-to-tip vector keeps its natural direction; the IK moves the joints as little as it can.

The stage is one compiled call per frame (`pinch_kernel.pinch_solve`) on the PH's own kinematic tree, the one the
mapper's `TipKinematics` holds: its tips and tip Jacobians, a damped least-squares step in its dual form (a 3n×3n
solve for n moved fingers, usually one), at most `iterations` steps, fewer once every tip is within `tolerance`
of its goal or a step moved no joint by more than `settle` [rad] (a goal out of reach within the limits: more
steps would repeat it); the fitter does not call it when no finger is nearer than `far`.

Calibration (per person, a few seconds): the person touches the thumb to each finger in turn, once, firmly.
`PinchCalibration.observe` takes every frame's person distances; `contact_distances()` gives each finger's
smallest distance plus a margin (3 mm), the contact distance for that person (fingers not pinched keep the
default, 10 mm for `mediapipe21`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shared.algorithms.fitting.pinch_kernel import pinch_solve
from shared.core.errors import MessageError, ParameterError
from shared.models.hands.tree import TipKinematics, kernel_array
from shared.models.human.keypoint_checks import checked_frame
from shared.models.human.layouts import MEDIAPIPE21, TIPS

FINGERS = ("index", "middle", "ring", "little")
DEFAULT_CONTACT = 0.010  # [m] for mediapipe21
DEFAULT_FAR = 0.040  # [m]


def pinch_weight(distance: np.ndarray, contact: np.ndarray, far: float) -> np.ndarray:
    """w(d) ∈ [0, 1]: 0 at or below `contact` [m], 1 at or above `far` [m], linear in between."""
    return np.clip((distance - contact) / (far - contact), 0.0, 1.0)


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

    `tips` is the PH's compiled forward kinematics (a `TipKinematics` of the PH, as the mapper's); `lower`,
    `upper` (20,) [rad] its joint limits; `contact_poses` (4, 20) [rad] a PH pose per finger whose thumb tip touches
    that finger's tip (`shared.models.human.motions.contact_pose`). The IK starts from the fitted angles blended
    towards the contact pose by 1 − w(d): from a touch it starts at a known touch (the PH's thumb–little opposition
    has poor local minima near the open hand), from afar at the fitted angles, and it needs no state from earlier
    frames.
    """

    def __init__(
        self,
        tips: TipKinematics,
        lower: np.ndarray,
        upper: np.ndarray,
        contact_poses: np.ndarray,
        contact: float | np.ndarray = DEFAULT_CONTACT,
        far: float = DEFAULT_FAR,
        iterations: int = 10,
        tolerance: float = 0.0005,
        damping: float = 1e-6,
        max_step: float = 0.3,
        settle: float = 1e-3,
    ):
        if not far > 0:
            raise ParameterError(f"far distance {far} m: expected > 0")
        if tips.n_tips != 5 or lower.size != 20:
            raise ParameterError(f"pinch stage: expected the PH's 5 digits, 20 joints; got {tips.n_tips}, {lower.size}")
        self.tips, self.lower, self.upper = tips, lower, upper
        self.contact, self.far = contact_array(contact, far), far
        self.iterations, self.tolerance, self.damping, self.max_step = iterations, tolerance, damping, max_step
        self.settle = settle
        self.contact_poses = np.array(contact_poses, dtype=np.float64)  # (4, 20) [rad]
        if self.contact_poses.shape != (4, lower.size):
            raise ParameterError(f"contact poses: expected shape (4, {lower.size}), got {self.contact_poses.shape}")
        self._lower, self._upper = kernel_array(lower), kernel_array(upper)
        # Compile the kernel now (or load it from Numba's cache, ~0.5 s), so that no frame waits for it.
        self.apply(self.contact_poses[0], np.zeros(4))

    def with_contact(self, contact: float | np.ndarray) -> PinchStage:
        """The same stage with other contact distances [m]."""
        return PinchStage(
            self.tips,
            self.lower,
            self.upper,
            self.contact_poses,
            contact,
            self.far,
            self.iterations,
            self.tolerance,
            self.damping,
            self.max_step,
            self.settle,
        )

    def apply(self, q: np.ndarray, human_distance: np.ndarray) -> PinchResult:
        """The stage on fitted PH joints `q` (20,) [rad] given the person's (4,) thumb–finger distances [m]."""
        q_out = np.array(q, dtype=np.float64)
        distance, natural, active = np.empty(4), np.empty(4), np.empty(4, dtype=np.bool_)
        human = kernel_array(np.asarray(human_distance, dtype=np.float64))
        steps = pinch_solve(
            *self.tips.tree.joints,
            *self.tips.tree.tips,
            *self.tips.hand_frame,
            q_out,
            human,
            self.contact,
            self.far,
            self.contact_poses,
            self._lower,
            self._upper,
            self.iterations,
            self.tolerance,
            self.damping,
            self.max_step,
            self.settle,
            distance,
            natural,
            active,
        )
        return PinchResult(q_out, distance, natural, active, int(steps))


class PinchCalibration:
    """Per-person contact distances from one deliberate pinch of each finger (see the module docstring)."""

    def __init__(self) -> None:
        self.smallest = np.full(4, np.inf)  # [m] per finger

    def observe(self, human_distance: np.ndarray) -> None:
        """Take one frame's person thumb–finger distances (4,) [m]."""
        np.minimum(self.smallest, human_distance, out=self.smallest)

    def observe_points(self, points: np.ndarray, side: str = "right", layout: str = MEDIAPIPE21) -> bool:
        """Take one frame of keypoints (N, 3) [m] in `layout`: its thumb–finger tip distances, if the frame passes
        the fit's checks (`keypoint_checks`); False (and nothing taken) for one that does not."""
        try:
            palm = checked_frame(points, side, layout)[3]
        except MessageError:
            return False
        tips = palm[TIPS]
        self.observe(np.sqrt(((tips[1:] - tips[0]) ** 2).sum(axis=1)))
        return True

    def contact_distances(
        self, margin: float = 0.003, default: float = DEFAULT_CONTACT, ceiling: float = 0.025
    ) -> np.ndarray:
        """(4,) [m]: each finger's smallest observed distance + `margin`, at most `ceiling`; `default` if unseen.

        A finger whose smallest distance stays above `ceiling` was not pinched: it keeps `default`.
        """
        c = self.smallest + margin
        return np.where(np.isfinite(self.smallest) & (c <= ceiling), c, default)


def calibrate_contact(
    frames: np.ndarray, side: str = "right", layout: str = MEDIAPIPE21, default: float = DEFAULT_CONTACT
) -> np.ndarray:
    """(4,) per-finger contact distances [m] (index, middle, ring, little) from a calibration recording: keypoints
    (T, N, 3) [m] of the person touching the thumb to each finger once (`PinchCalibration`; a finger never
    pinched gets `default` [m]). Frames without a hand (NaN) or failing the fit's checks are skipped;
    `KeypointFitter(contact_distance=...)` takes the result."""
    calibration = PinchCalibration()
    for points in frames:
        calibration.observe_points(points, side, layout)
    return calibration.contact_distances(default=default)
