"""Per-frame fit of the paradigmatic hand's 20 joints to a person's hand keypoints.

One frame: check the points (`keypoint_checks`), mirror a left hand, estimate the palm frame (`palm`), take
the person's link lengths (`geometry`, calibrated over the first frames), set each digit's angles from its bone
directions (closed form), refine them by Gauss–Newton on the positions of every joint and tip after the digit
bases (analytic Jacobians, all digits at once, `chains`), clamp to the PH's joint limits, then make the person's
thumb–finger contacts the PH's (`pinch`). The joint angles are the PH's; the positions are the person's, so the
residual measures how well the PH's joint structure explains this hand.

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
from shared.human.chains import ChainGeometry, chain_points, chain_points_and_jacobian, ph_geometry
from shared.human.geometry import LengthCalibration, link_lengths, person_geometry
from shared.human.keypoint_checks import check_side, check_time, checked_frame
from shared.human.layouts import DIGIT_POINTS, MEDIAPIPE21, TIPS, point_count
from shared.human.motions import contact_pose
from shared.human.palm import mirror
from shared.human.pinch import DEFAULT_CONTACT, DEFAULT_FAR, FINGERS, PinchStage

_FITTED = DIGIT_POINTS[:, 1:]  # (5, 3) the points the fit matches (bases are the frame's own points)
_FINGER = np.array([0.0, 1.0, 1.0, 1.0, 1.0])  # the thumb's distal bone turns sideways: not in its flexion plane
_AXIS_WEIGHT = 1 / 0.03  # [1/m]
_UNDEFINED2 = 0.005**2  # [m²]
_EYE4 = np.eye(4)
_CARRY_TO_LAST = np.array([0.0, 1.0, 1.0, 1.0, 1.0])  # the thumb's last joint is not a flexion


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


def initial_angles(palm_points: np.ndarray, previous: np.ndarray) -> np.ndarray:
    """(5, 4) [rad] closed-form angles from bone directions in the palm frame (limits not applied).

    The azimuth of a digit (ab/adduction, thumb CMC rotation) comes from its first bone's horizontal direction
    and its flexion axis; where both vanish (a straight digit standing up from the palm) it is undefined and
    `previous` (5, 4) keeps it. Each flexion is the angle of a bone in the digit's vertical plane
    minus the previous bone's; the thumb's IP is the distal bone's sideways angle.
    """
    chain = palm_points[DIGIT_POINTS]  # (5, 4, 3)
    bones = chain[:, 1:] - chain[:, :-1]  # (5, 3, 3)
    # The digit's direction u: its first bone seen from above, plus (for a curled digit, whose later bones point
    # back) the flexion axis h = u × z from the bones' cross products, turned to u. Weight of the latter [1/m].
    b0, b1, b2 = bones[:, 0], bones[:, 1], bones[:, 2]
    nx = b0[:, 1] * b1[:, 2] - b0[:, 2] * b1[:, 1] + (b1[:, 1] * b2[:, 2] - b1[:, 2] * b2[:, 1]) * _FINGER
    ny = b0[:, 2] * b1[:, 0] - b0[:, 0] * b1[:, 2] + (b1[:, 2] * b2[:, 0] - b1[:, 0] * b2[:, 2]) * _FINGER
    sx = b0[:, 0] - ny * _AXIS_WEIGHT
    sy = b0[:, 1] + nx * _AXIS_WEIGHT
    # The thumb's metacarpal and proximal bones seen from above (its curl is weak, its flexion axis noisy).
    sx[0], sy[0] = 2 * b0[0, 0] + b1[0, 0], 2 * b0[0, 1] + b1[0, 1]
    a = np.arctan2(sx, sy)
    undefined = sx * sx + sy * sy < _UNDEFINED2
    if undefined.any():
        a[undefined] = previous[undefined, 0]
    sa, ca = np.sin(a), np.cos(a)
    along = bones[..., 0] * sa[:, None] + bones[..., 1] * ca[:, None]  # (5, 3) in the digit plane
    up = bones[..., 2]
    q = np.empty((5, 4))
    q[:, 0] = a
    q[:, 1] = np.arctan2(up[:, 0], along[:, 0])
    # Each flexion: the angle from the previous bone to this one in the digit plane, wrapped by atan2.
    q[:, 2:] = np.arctan2(
        along[:, :2] * up[:, 1:] - up[:, :2] * along[:, 1:], along[:, :2] * along[:, 1:] + up[:, :2] * up[:, 1:]
    )
    # Thumb IP: the distal bone's angle out of the flexion plane, towards h = (cos a, −sin a, 0).
    bx, by, bz = bones[0, 2].tolist()
    sa0, ca0 = float(sa[0]), float(ca[0])
    a1, u1 = float(along[0, 1]), float(up[0, 1])
    n1 = math.hypot(a1, u1) or 1.0
    q[0, 3] = math.atan2(bx * ca0 - by * sa0, (a1 * (bx * sa0 + by * ca0) + u1 * bz) / n1)
    return q


def clamped_start(raw: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """(5, 4) [rad] `initial_angles` within the limits, clamped base to tip so that later bones keep their direction.

    When a flexion is clamped, the angle it could not take is handed on to the next flexion of the digit (not to
    the thumb's IP, which turns sideways).
    """
    q = np.empty((5, 4))
    q[:, :2] = np.minimum(np.maximum(raw[:, :2], lower[:, :2]), upper[:, :2])
    carry = raw[:, 1] - q[:, 1]
    q[:, 2] = np.minimum(np.maximum(raw[:, 2] + carry, lower[:, 2]), upper[:, 2])
    carry = (carry + raw[:, 2] - q[:, 2]) * _CARRY_TO_LAST
    q[:, 3] = np.minimum(np.maximum(raw[:, 3] + carry, lower[:, 3]), upper[:, 3])
    return q


def refine(
    q: np.ndarray, targets: np.ndarray, geometry: ChainGeometry, lower: np.ndarray, upper: np.ndarray, damping: float
) -> np.ndarray:
    """One damped Gauss–Newton step of the joint angles (5, 4) [rad] towards `targets` (5, 3, 3) [m], clamped."""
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
        iterations: int = 2,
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
        self.lower = self.ph.lower.reshape(5, 4)
        self.upper = self.ph.upper.reshape(5, 4)
        self.ph_geometry = ph_geometry(self.ph)
        poses = np.array([contact_pose(self.ph.name, finger) for finger in FINGERS])
        self.pinch_stage = PinchStage(
            self.ph_geometry, self.ph.lower, self.ph.upper, poses, contact_distance, far_distance
        )
        self.calibration = LengthCalibration(calibration_frames)
        self.previous = self.ph.neutral().reshape(5, 4).copy()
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
        right, origin, rotation, palm = checked_frame(points, self.side, self.layout)
        calibration = self.calibration
        lengths = calibration.lengths if calibration.done else calibration.update(link_lengths(palm))
        geometry = person_geometry(palm, lengths)
        targets = palm[_FITTED]
        q = clamped_start(initial_angles(palm, self.previous), self.lower, self.upper)
        for _ in range(self.iterations):
            q = refine(q, targets, geometry, self.lower, self.upper, self.damping)
        fitted_palm = np.empty((21, 3))
        fitted_palm[0] = 0.0
        fitted_palm[DIGIT_POINTS[:, 0]] = geometry.bases
        fitted_palm[_FITTED] = chain_points(q, geometry)
        fitted = fitted_palm @ rotation.T + origin
        residual = np.sqrt(((fitted - right) ** 2).sum(axis=1))
        tips = right[TIPS]
        human = np.sqrt(((tips[1:] - tips[0]) ** 2).sum(axis=1))
        q_fit = q.ravel()
        if self.pinch:
            pinched = self.pinch_stage.apply(q_fit, human)
            q_out, ph_distance, active = pinched.q, pinched.ph_distance, pinched.active
        else:
            ph_tips = chain_points(q_fit, self.ph_geometry)[:, 2]
            q_out, active = q_fit, np.zeros(4, dtype=bool)
            ph_distance = np.sqrt(((ph_tips[1:] - ph_tips[0]) ** 2).sum(axis=1))
        at_limit = (q_fit <= self.ph.lower + 1e-9) | (q_fit >= self.ph.upper - 1e-9)
        self.previous = q
        if t is not None:
            self.last_time = t
        if self.side == "left":
            fitted = mirror(fitted)
        return FitResult(
            q_out,
            q_fit,
            fitted,
            residual,
            origin,
            rotation,
            human,
            ph_distance,
            active,
            at_limit,
            not self.calibration.done,
            (time.perf_counter() - start) * 1e6,
        )
