"""Per-frame fit of the paradigmatic hand's 20 joints to a person's hand keypoints.

One frame: check the points (`keypoint_checks`), mirror a left hand, estimate the palm frame (`palm`), take
the person's link lengths (`geometry`, calibrated over the first frames), set each digit's angles from its bone
directions (closed form in `fit_kernel`, clamped to the PH's limits base to tip), refine them by damped
Gauss–Newton on the positions of every joint and tip after the digit bases (analytic Jacobians, `chains`; digits
share no joint: one batched 4×4 solve), clamp to the limits, then make the person's thumb–finger contacts the
PH's (`pinch`). The joint angles are the PH's; the positions are the person's, so the residual measures how well
the PH's joint structure explains this hand.

`KeypointFitter` carries what spans frames (the calibration, the previous solution used where a frame's bones
leave an angle undefined, the previous time stamp); it knows no transport and no clock beyond the frame times it
is given. Filtering (`filters.OneEuroFilter`) is the caller's choice, before the fit.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from shared.errors import ParameterError
from shared.hands import HandKinematics, load_hand
from shared.human.chains import ChainGeometry, chain_points_and_jacobian, ph_geometry
from shared.human.fit_kernel import clamp_start, digit_points, start_angles
from shared.human.geometry import LengthCalibration, link_lengths
from shared.human.keypoint_checks import check_side, check_time, checked_frame
from shared.human.layouts import DIGIT_POINTS, MEDIAPIPE21, TIPS, point_count
from shared.human.motions import contact_pose
from shared.human.palm import mirror
from shared.human.pinch import DEFAULT_CONTACT, DEFAULT_FAR, FINGERS, PinchStage

_FITTED = DIGIT_POINTS[:, 1:]  # (5, 3) the points the fit matches (bases are the frame's own points)
_BASES = DIGIT_POINTS[:, 0]
_TIPS = TIPS.tolist()
_DIGIT_ROWS = DIGIT_POINTS.tolist()
_EYE4 = np.eye(4)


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


def refine(
    q: np.ndarray, targets: np.ndarray, geometry: ChainGeometry, lower: np.ndarray, upper: np.ndarray, damping: float
) -> np.ndarray:
    """One damped Gauss–Newton step of all digits' joints (5, 4) [rad] towards `targets` (5, 3, 3) [m], clamped.

    Vectorized over the digits (one batched 4×4 solve): at five digits this beats per-digit float code.
    """
    points, jac = chain_points_and_jacobian(q, geometry)
    j = jac.reshape(5, 9, 4)
    jt = j.transpose(0, 2, 1)
    r = (points - targets).reshape(5, 9, 1)
    step = np.linalg.solve(jt @ j + damping * _EYE4, jt @ r)[..., 0]
    return np.minimum(np.maximum(q - step, lower), upper)


class KeypointFitter:
    """Fits the PH to one person's keypoints frame after frame (the state that spans frames lives here).

    `contact_distance` [m] is a scalar or per finger (index, middle, ring, little); `pinch=False` skips the pinch
    stage (q = q_fit). `iterations` Gauss–Newton steps follow the closed-form start.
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
    ):
        self.ph = ph if ph is not None else load_hand("paradigmatic")
        self.side = check_side(side)
        point_count(layout)
        self.layout = layout
        if iterations < 0:
            raise ParameterError(f"iterations {iterations}: expected ≥ 0")
        self.iterations, self.damping, self.pinch = iterations, damping, pinch
        self.ph_geometry = ph_geometry(self.ph)
        poses = np.array([contact_pose(self.ph.name, finger) for finger in FINGERS])
        self.pinch_stage = PinchStage(
            self.ph_geometry, self.ph.lower, self.ph.upper, poses, contact_distance, far_distance
        )
        self.calibration = LengthCalibration(calibration_frames)
        self._previous: list[float] = self.ph.neutral().tolist()
        self._lengths: list[list[float]] | None = None
        self._lower4, self._upper4 = self.ph.lower.reshape(5, 4), self.ph.upper.reshape(5, 4)
        self._lo = self.ph.lower.reshape(5, 4).tolist()
        self._hi = self.ph.upper.reshape(5, 4).tolist()
        self._ph_bases = self.ph_geometry.bases.tolist()
        self._ph_lengths = self.ph_geometry.lengths.tolist()
        self.last_time: float | None = None

    def set_contact_distance(self, contact_distance: float | np.ndarray) -> None:
        """Per-person contact distances [m] (e.g. `PinchCalibration.contact_distances()`)."""
        s = self.pinch_stage
        self.pinch_stage = PinchStage(s.geometry, s.lower, s.upper, s.contact_poses, contact_distance, s.far)

    def fit(self, points: np.ndarray, t: float | None = None) -> FitResult:
        """Fit one frame of keypoints (N, 3) [m] in `layout`, taken at time `t` [s] (checked to increase).

        Raises `MessageError` (reason: see `keypoint_checks`) for a frame that must not be used; the state is then
        unchanged, so the caller can hold its last result.
        """
        start = time.perf_counter()
        if t is not None:
            check_time(t, self.last_time)
        _, origin, rotation, palm = checked_frame(points, self.side, self.layout)
        calibration = self.calibration
        if not calibration.done or self._lengths is None:
            self._lengths_array = calibration.update(link_lengths(palm))
            self._lengths = self._lengths_array.tolist()
        rows = palm.tolist()
        q: list[float] = []
        for c, (ib, i1, i2, i3) in enumerate(_DIGIT_ROWS):
            start_c = start_angles(rows[ib], rows[i1], rows[i2], rows[i3], c == 0, self._previous[4 * c])
            q += clamp_start(start_c, self._lo[c], self._hi[c], c == 0)
        if self.iterations:
            q4 = np.array(q).reshape(5, 4)
            geometry = ChainGeometry(palm[_BASES], self._lengths_array)
            targets = palm[_FITTED]
            for _ in range(self.iterations):
                q4 = refine(q4, targets, geometry, self._lower4, self._upper4, self.damping)
            q = q4.ravel().tolist()
        fitted = [0.0] * 63  # (21, 3) flat, palm frame; the wrist stays at the origin
        residual = [0.0] * 21
        for c, (ib, i1, i2, i3) in enumerate(_DIGIT_ROWS):
            base = rows[ib]
            fitted[3 * ib : 3 * ib + 3] = base
            points_c = digit_points(q[4 * c : 4 * c + 4], base, self._lengths[c], c == 0)
            for i, p in zip((i1, i2, i3), points_c):
                fitted[3 * i : 3 * i + 3] = p
                k = rows[i]
                residual[i] = math.sqrt((p[0] - k[0]) ** 2 + (p[1] - k[1]) ** 2 + (p[2] - k[2]) ** 2)
        fitted_input = np.array(fitted).reshape(21, 3) @ rotation.T + origin
        tips = [rows[i] for i in _TIPS]
        human = [math.dist(tips[0], tip) for tip in tips[1:]]
        q_fit = np.array(q)
        if self.pinch and min(human) < self.pinch_stage.far:
            pinched = self.pinch_stage.apply(q_fit, np.array(human))
            q_out, ph_distance, active = pinched.q, pinched.ph_distance, pinched.active
        else:
            ph_tips = [
                digit_points(q[4 * c : 4 * c + 4], self._ph_bases[c], self._ph_lengths[c], c == 0)[2] for c in range(5)
            ]
            q_out, active = q_fit, np.zeros(4, dtype=bool)
            ph_distance = np.array([math.dist(ph_tips[0], tip) for tip in ph_tips[1:]])
        at_limit = (q_fit <= self.ph.lower + 1e-9) | (q_fit >= self.ph.upper - 1e-9)
        self._previous = q
        if t is not None:
            self.last_time = t
        if self.side == "left":
            fitted_input = mirror(fitted_input)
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
