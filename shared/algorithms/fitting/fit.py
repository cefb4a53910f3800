"""Per-frame fit of the paradigmatic hand's 20 joints to a person's hand keypoints.

One frame: check the points (`keypoint_checks`), mirror a left hand, estimate the palm frame (`palm`), take
the person's link lengths (`geometry`, calibrated over the first frames), start each digit from the previous
frame's angles (or, on the first frame, after a jump or a poor warm result, from its bone directions in closed
form, clamped to the PH's limits base to tip; a poor warm result no worse than one whose restart lost keeps the
warm start, see README), refine them by damped Gauss–Newton steps within the limits on the positions of every
joint and tip after the digit bases (digits share no joint), then make the person's thumb–finger contacts the
PH's (`pinch`). Start and steps of all five digits are one compiled call (`fit_kernel.fit_frame`) on the digit
chains' trees (`digit_tree`), the mapper's kinematics kernels. The joint angles are the PH's; the positions are
the person's, so the residual measures how well the PH's joint structure explains this hand.

`KeypointFitter` carries what spans frames (the calibration, the previous solution and points for the warm
start, the costs at which restarts lost, the previous time stamp); it knows no transport and no clock beyond
the frame times it is given. Filtering (`filters.OneEuroFilter`) is the caller's choice, before the fit.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from shared.algorithms.fitting.fit_kernel import fit_frame
from shared.algorithms.fitting.pinch import DEFAULT_CONTACT, DEFAULT_FAR, FINGERS, PinchStage
from shared.core.errors import ParameterError
from shared.models.hands import HandKinematics, load_hand
from shared.models.hands.tree import TipKinematics, kernel_array
from shared.models.human.chains import N_DIGITS, ChainGeometry, ph_geometry
from shared.models.human.digit_tree import digit_trees, set_geometry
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
_AT_BASE = np.zeros((N_DIGITS, 3))  # [m] the person's chains start at the origin: each digit is fitted relative
# to its keypoint base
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
        self.iterations, self.damping, self.pinch = int(iterations), float(damping), pinch
        self.ph_geometry = ph_geometry(self.ph)
        poses = np.array([contact_pose(self.ph.name, finger) for finger in FINGERS])
        self.pinch_stage = PinchStage(
            TipKinematics(self.ph), self.ph.lower, self.ph.upper, poses, contact_distance, far_distance
        )
        self.calibration = LengthCalibration(calibration_frames)
        self._previous = kernel_array(self.ph.neutral())
        self._warm = False  # the first frame starts from the closed form
        # per digit, the warm cost [m²] at which its last residual restart lost (0: none): no restart below it
        self._held = np.zeros(N_DIGITS)
        self.warm_start, self.restart_residual, self.restart_motion = warm_start, restart_residual, restart_motion
        self._rows = np.zeros((21, 3))  # [m] the previous frame's palm-frame keypoints
        self._lower, self._upper = kernel_array(self.ph.lower), kernel_array(self.ph.upper)
        # The fit's chains (`fit_kernel`): the person's five digits (their lengths written in at each calibration
        # update), then the PH's own for its tips at the fitted angles.
        ph_chains = self.ph_geometry
        self._trees = digit_trees(
            ChainGeometry(np.vstack([_AT_BASE, ph_chains.bases]), np.vstack([ph_chains.lengths, ph_chains.lengths]))
        )
        self._tree_arrays = (*self._trees.joints, *self._trees.tips)
        self._tree_lengths: list[list[float]] | None = None  # the calibration estimate the trees hold
        self._fit_frame(np.zeros((21, 3)), self._previous, self._rows, self._held.copy(), True)  # compile or load
        self._lower_eps, self._upper_eps = self.ph.lower + 1e-9, self.ph.upper - 1e-9
        self.last_time: float | None = None

    def _fit_frame(
        self, palm: np.ndarray, previous: np.ndarray, moved: np.ndarray, held: np.ndarray, warm: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """`fit_kernel.fit_frame` on palm-frame keypoints (21, 3) [m] from `previous` (20,) [rad] and `moved`
        (21, 3) [m], `held` (5,) [m²] updated in place: q (20,) [rad], fitted (21, 3) [m, palm frame], residual
        (21,) [m], PH tips (5, 3) [m]. The constructor calls it once, so that the first frame does not wait for
        Numba to compile or load the kernel (~40 ms from its cache)."""
        q, fitted, residual, ph_tips = np.empty(4 * N_DIGITS), np.empty((21, 3)), np.empty(21), np.empty((N_DIGITS, 3))
        fit_frame(
            *self._tree_arrays,
            palm,
            self._lower,
            self._upper,
            previous,
            moved,
            held,
            warm,
            self.iterations,
            self.damping,
            self.restart_residual**2 * 3,
            self.restart_motion**2,
            q,
            fitted,
            residual,
            ph_tips,
        )
        return q, fitted, residual, ph_tips

    def set_contact_distance(self, contact_distance: float | np.ndarray) -> None:
        """Per-person contact distances [m] (e.g. `PinchCalibration.contact_distances()`)."""
        self.pinch_stage = self.pinch_stage.with_contact(contact_distance)

    def _frame(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[list[float]]]:
        """The checked frame: palm origin (3,), rotation (3, 3) (arrays, input frame, mirrored if left), and the
        points in the palm frame [m], as an array (21, 3) and as 21 rows of floats.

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
        palm = (arr - origin) @ rotation
        palm_rows = palm.tolist()
        if sum([palm_rows[i][2] for i in _CHIRAL]) < _CHIRAL_BELOW:
            return self._checked(points)
        return origin, rotation, palm, palm_rows

    def _checked(self, points: np.ndarray):
        _, origin, rotation, palm = checked_frame(points, self.side, self.layout)  # raises for a bad frame
        palm = kernel_array(palm)
        return origin, rotation, palm, palm.tolist()

    def fit(self, points: np.ndarray, t: float | None = None) -> FitResult:
        """Fit one frame of keypoints (N, 3) [m] in `layout`, taken at time `t` [s] (checked to increase).

        Raises `MessageError` (reason: see `keypoint_checks`) for a frame that must not be used; the state is then
        unchanged, so the caller can hold its last result.
        """
        start = time.perf_counter()
        if t is not None:
            check_time(t, self.last_time)
        origin, rotation, palm, rows = self._frame(points)
        calibration = self.calibration
        lengths = calibration.floats if calibration.done else calibration.update_floats(link_lengths(rows))
        assert lengths is not None  # a done calibration has its estimate
        if lengths is not self._tree_lengths:  # a new estimate (each calibration frame, or `calibration.set`)
            set_geometry(self._trees, ChainGeometry(_AT_BASE, np.array(lengths)))
            self._tree_lengths = lengths
        held = self._held.copy()
        q_fit, fitted, residual, ph_tips = self._fit_frame(palm, self._previous, self._rows, held, self._warm)
        fitted_input = fitted @ rotation.T + origin
        tips = [rows[i] for i in _TIPS]
        human = [math.dist(tips[0], tip) for tip in tips[1:]]
        stage = self.pinch_stage
        q_out: np.ndarray
        ph_distance: np.ndarray
        active: np.ndarray
        if self.pinch and min(human) < stage.far:
            pinched = stage.apply(q_fit, np.array(human))
            q_out, ph_distance, active = pinched.q, pinched.ph_distance, pinched.active
        else:
            q_out, active = q_fit, np.zeros(4, dtype=bool)
            thumb, *fingers = ph_tips.tolist()
            ph_distance = np.array([math.dist(thumb, tip) for tip in fingers])
        at_limit = (q_fit <= self._lower_eps) | (q_fit >= self._upper_eps)
        self._previous, self._warm, self._rows, self._held = q_fit.copy(), self.warm_start, palm, held
        if t is not None:
            self.last_time = t
        if self.side == "left":
            fitted_input *= _MIRROR
        return FitResult(
            q_out,
            q_fit,
            fitted_input,
            residual,
            origin,
            rotation,
            np.array(human),
            ph_distance,
            active,
            at_limit,
            not calibration.done,
            (time.perf_counter() - start) * 1e6,
        )
