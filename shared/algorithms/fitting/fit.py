"""Per-frame fit of the paradigmatic hand's 20 joints to a person's hand keypoints.

One frame: check the points (`keypoint_checks`), mirror a left hand, estimate the palm frame (`palm`), take
the person's link lengths (`geometry`, calibrated over the first frames), start each digit from the previous
frame's angles (or, on the first frame, after a jump or a poor warm result, from its bone directions: closed
form in `fit_kernel`, clamped to the PH's limits base to tip; a poor warm result no worse than one whose
restart lost keeps the warm start, see README), refine them by damped Gauss–Newton steps within
the limits on the positions of every joint and tip after the digit bases (per digit in plain floats,
`fit_kernel`; digits share no joint), then make the person's thumb–finger contacts the PH's (`pinch`). The
joint angles are the PH's; the positions are the person's, so the residual measures how well the PH's joint
structure explains this hand.

`KeypointFitter` carries what spans frames (the calibration, the previous solution and points for the warm
start, the costs at which restarts lost, the previous time stamp); it knows no transport and no clock beyond
the frame times it is given. Filtering (`filters.OneEuroFilter`) is the caller's choice, before the fit.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from shared.algorithms.fitting.fit_kernel import clamp_start, fit_finger, fit_thumb, score, start_angles
from shared.algorithms.fitting.pinch import DEFAULT_CONTACT, DEFAULT_FAR, FINGERS, PinchStage
from shared.core.errors import ParameterError
from shared.models.hands import HandKinematics, load_hand
from shared.models.hands.tree import TipKinematics
from shared.models.human.chains import ph_geometry
from shared.models.human.geometry import LengthCalibration, link_lengths
from shared.models.human.keypoint_checks import (
    BONE_LENGTH_RANGE,
    PALM_LENGTH_RANGE,
    WRONG_SIDE_BELOW,
    check_side,
    check_time,
    checked_frame,
)
from shared.models.human.layouts import (
    BONES,
    DIGIT_POINTS,
    MEDIAPIPE21,
    MIDDLE_MCP,
    TIPS,
    WRIST,
    point_count,
    to_mediapipe21,
)
from shared.models.human.motions import contact_pose
from shared.models.human.palm import CHIRAL_POINTS, palm_axes

_FITTED = DIGIT_POINTS[:, 1:]  # (5, 3) the points the fit matches (bases are the frame's own points)
_TIPS = TIPS.tolist()
_DIGIT_ROWS = DIGIT_POINTS.tolist()
_MIRROR = np.array([-1.0, 1.0, 1.0])
# The bone-length check in floats: (parent, child, lowest², highest²) [m²], the palm (wrist → middle MCP) first.
_BONE_LIMITS = [(WRIST, MIDDLE_MCP, PALM_LENGTH_RANGE[0] ** 2, PALM_LENGTH_RANGE[1] ** 2)] + [
    (parent, child, BONE_LENGTH_RANGE[0] ** 2, BONE_LENGTH_RANGE[1] ** 2) for parent, child in BONES
]
_CHIRAL = CHIRAL_POINTS.tolist()
_CHIRAL_BELOW = WRONG_SIDE_BELOW * len(_CHIRAL)  # on the sum of the heights


class FitResult(NamedTuple):
    """One frame's fit. Points are in the input frame (unmirrored), as the keypoints were given."""

    q: np.ndarray  # (20,) [rad] PH joints, canonical order, within the PH limits (after the pinch stage)
    q_fit: np.ndarray  # (20,) [rad] the angles fitted to the keypoints, before the pinch stage
    fitted: np.ndarray  # (21, 3) [m] the person-scaled model's points at q_fit
    residual: np.ndarray  # (21,) [m] keypoint-to-fitted-point distance; 0 at the wrist and digit bases
    palm_origin: np.ndarray  # (3,) [m] palm frame origin in the input frame (mirrored if left)
    palm_rotation: np.ndarray  # (3, 3) palm frame axes (columns) in the input frame (mirrored if left)
    human_distance: np.ndarray  # (4,) [m] person's thumb-tip to index/middle/ring/little tip
    ph_distance: np.ndarray  # (4,) [m] PH thumb-tip to finger-tip distance at q
    pinch_active: np.ndarray  # (4,) bool: fingers the pinch stage moved
    at_limit: np.ndarray  # (20,) bool: joints of q_fit held at a limit
    calibrating: bool  # link lengths still being calibrated
    fit_us: float  # [µs] time spent in `fit` for this frame


# Index of the 15 fitted points in the 21 (for the residual); the others are the wrist and digit bases.
FITTED_POINTS = np.sort(_FITTED.ravel())


class KeypointFitter:
    """Fits the PH to one person's keypoints frame after frame (the state that spans frames lives here).

    `contact_distance` [m] is a scalar or per finger (index, middle, ring, little); `pinch=False` skips the pinch
    stage (q = q_fit). `iterations` Gauss–Newton steps (each within the limits) follow the closed-form start.
    """

    def __init__(
        self,
        ph: HandKinematics | None = None,
        *,
        side: str = "right",
        layout: str = MEDIAPIPE21,
        contact_distance: float | np.ndarray = DEFAULT_CONTACT,
        far_distance: float = DEFAULT_FAR,
        calibration_frames: int = 30,
        iterations: int = 1,
        damping: float = 1e-6,
        pinch: bool = True,
        warm_start: bool = True,
        restart_residual: float = 0.008,
        restart_motion: float = 0.015,
    ):
        self.ph = ph if ph is not None else load_hand("paradigmatic")
        self.side = check_side(side)
        self._count = point_count(layout)
        self.layout = layout
        if iterations < 0:
            raise ParameterError(f"iterations {iterations}: expected ≥ 0")
        self.iterations, self.damping, self.pinch = iterations, damping, pinch
        self.ph_geometry = ph_geometry(self.ph)
        poses = np.array([contact_pose(self.ph.name, finger) for finger in FINGERS])
        self.pinch_stage = PinchStage(
            TipKinematics(self.ph), self.ph.lower, self.ph.upper, poses, contact_distance, far_distance
        )
        self.calibration = LengthCalibration(calibration_frames)
        self._previous: list[float] = self.ph.neutral().tolist()
        self._warm = False  # the first frame starts from the closed form
        # per digit, the warm cost [m²] at which its last residual restart lost (0: none): no restart below it
        self._held = [0.0] * 5
        self.warm_start, self.restart_residual, self.restart_motion = warm_start, restart_residual, restart_motion
        self._rows: list[list[float]] = []
        self._lo = self.ph.lower.reshape(5, 4).tolist()
        self._hi = self.ph.upper.reshape(5, 4).tolist()
        self._ph_bases = self.ph_geometry.bases.tolist()
        self._ph_lengths = self.ph_geometry.lengths.tolist()
        # per digit: index, base point, thumb?, its kernel, its limits [rad], the PH's own base and lengths [m]
        self._digits = [
            (c, row[0], c == 0, fit_thumb if c == 0 else fit_finger, self._lo[c], self._hi[c], ph)
            for c, row, ph in zip(range(5), _DIGIT_ROWS, zip(self._ph_bases, self._ph_lengths))
        ]
        self._lower_eps, self._upper_eps = self.ph.lower + 1e-9, self.ph.upper - 1e-9
        self.last_time: float | None = None

    def set_contact_distance(self, contact_distance: float | np.ndarray) -> None:
        """Per-person contact distances [m] (e.g. `PinchCalibration.contact_distances()`)."""
        self.pinch_stage = self.pinch_stage.with_contact(contact_distance)

    def _frame(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[list[float]]]:
        """The checked frame: palm origin (3,), rotation (3, 3) (arrays, input frame, mirrored if left), and the
        points in the palm frame (21 rows of floats [m]).

        The checks of `keypoint_checks.checked_frame` in floats on the common path; a frame that fails one is
        handed to `checked_frame`, which raises with its reason (same reasons, same order, same messages).
        """
        arr = np.asarray(points, dtype=float)
        if arr.shape != (self._count, 3):
            return self._checked(points)
        if self.layout != MEDIAPIPE21:
            arr = to_mediapipe21(arr, self.layout)
        if self.side == "left":
            arr = arr * _MIRROR
        rows = arr.tolist()
        for parent, child, low2, high2 in _BONE_LIMITS:  # NaN, inf and all-zero frames fail here too
            (ax, ay, az), (bx, by, bz) = rows[parent], rows[child]
            x, y, z = bx - ax, by - ay, bz - az
            if not low2 <= x * x + y * y + z * z <= high2:
                return self._checked(points)
        rotation = np.array(palm_axes(rows[WRIST], rows[5], rows[MIDDLE_MCP], rows[17]))
        origin = arr[WRIST]
        palm = ((arr - origin) @ rotation).tolist()
        if sum([palm[i][2] for i in _CHIRAL]) < _CHIRAL_BELOW:
            return self._checked(points)
        return origin, rotation, palm

    def _checked(self, points: np.ndarray):
        _, origin, rotation, palm = checked_frame(points, self.side, self.layout)  # raises for a bad frame
        return origin, rotation, palm.tolist()

    def fit(self, points: np.ndarray, t: float | None = None) -> FitResult:
        """Fit one frame of keypoints (N, 3) [m] in `layout`, taken at time `t` [s] (checked to increase).

        Raises `MessageError` (reason: see `keypoint_checks`) for a frame that must not be used; the state is then
        unchanged, so the caller can hold its last result.
        """
        start = time.perf_counter()
        if t is not None:
            check_time(t, self.last_time)
        origin, rotation, rows = self._frame(points)
        calibration = self.calibration
        lengths = calibration.floats if calibration.done else calibration.update_floats(link_lengths(rows))
        assert lengths is not None  # a done calibration has its estimate
        iterations, damping = self.iterations, self.damping
        q: list[float] = []
        fitted = [0.0, 0.0, 0.0]  # (21, 3) flat, palm frame; the wrist stays at the origin
        residual = [0.0]
        previous, warm, retry2 = self._previous, self._warm, self.restart_residual**2 * 3
        held = list(self._held)
        moved, jump2 = self._rows, self.restart_motion**2
        ph_tips = []
        for c, ib, thumb, kernel, lo_c, hi_c, ph in self._digits:
            base, p1, p2, p3 = rows[ib : ib + 4]  # a digit's four points are consecutive
            lengths_c = lengths[c]
            cold = not warm
            if warm:  # from the previous frame's solution, unless the digit's points jumped since
                _, m1, m2, m3 = moved[ib : ib + 4]
                x, y, z = p1[0] - m1[0], p1[1] - m1[1], p1[2] - m1[2]
                cold = x * x + y * y + z * z > jump2
                if not cold:
                    x, y, z = p2[0] - m2[0], p2[1] - m2[1], p2[2] - m2[2]
                    cold = x * x + y * y + z * z > jump2
                    if not cold:
                        x, y, z = p3[0] - m3[0], p3[1] - m3[1], p3[2] - m3[2]
                        cold = x * x + y * y + z * z > jump2
                fit_c = kernel(
                    previous[4 * c : 4 * c + 4], base, p1, p2, p3, lengths_c, lo_c, hi_c, iterations, damping, ph
                )
                jumped = cold
                cold = cold or (fit_c[2] > retry2 and fit_c[2] > held[c])
            if cold:  # from the closed-form start (first frame, or the warm start ended far from the points)
                q_s = clamp_start(start_angles(base, p1, p2, p3, thumb, previous[4 * c]), lo_c, hi_c, thumb)
                if iterations:
                    fit_s = kernel(q_s, base, p1, p2, p3, lengths_c, lo_c, hi_c, iterations, damping, ph)
                else:
                    fit_s = score(q_s, base, p1, p2, p3, lengths_c, thumb, ph)
                if warm and not jumped:  # a residual restart: hold off the next while the warm result is no worse
                    held[c] = 0.0 if fit_s[2] < fit_c[2] else fit_c[2]
                if not warm or fit_s[2] < fit_c[2]:
                    fit_c = fit_s
            q_c, (u1, u2, u3), _, (d1, d2, d3), ph_tip = fit_c
            ph_tips.append(ph_tip)
            q += q_c
            fitted += (*base, *u1, *u2, *u3)
            residual += (0.0, d1, d2, d3)
        fitted_input = np.array(fitted).reshape(21, 3) @ rotation.T + origin
        tips = [rows[i] for i in _TIPS]
        human = [math.dist(tips[0], tip) for tip in tips[1:]]
        q_fit = np.array(q)
        stage = self.pinch_stage
        q_out: np.ndarray
        ph_distance: np.ndarray
        active: np.ndarray
        if self.pinch and min(human) < stage.far:
            pinched = stage.apply(q_fit, np.array(human))
            q_out, ph_distance, active = pinched.q, pinched.ph_distance, pinched.active
        else:
            q_out, active = q_fit, np.zeros(4, dtype=bool)
            ph_distance = np.array([math.dist(ph_tips[0], tip) for tip in ph_tips[1:]])
        at_limit = (q_fit <= self._lower_eps) | (q_fit >= self._upper_eps)
        self._previous, self._warm, self._rows, self._held = q, self.warm_start, rows, held
        if t is not None:
            self.last_time = t
        if self.side == "left":
            fitted_input *= _MIRROR
        return FitResult(
            q_out,
            q_fit,
            fitted_input,
            np.array(residual),
            origin,
            rotation,
            np.array(human),
            ph_distance,
            active,
            at_limit,
            not calibration.done,
            (time.perf_counter() - start) * 1e6,
        )
