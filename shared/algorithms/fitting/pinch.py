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

The stage runs in plain floats (the fitter calls it per frame): tips and tip Jacobians per digit
(`fit_kernel.tip_and_jacobian`), a damped least-squares step in its dual form (a 3n×3n solve for n moved
fingers, usually one; two by 3×3 blocks), at most `iterations` steps, fewer once every tip is within `tolerance`
of its goal or a step moved no joint by more than `settle` [rad] (a goal out of reach within the limits: more
steps would repeat it); the fitter does not call it when no finger is nearer than `far`.

Calibration (per person, a few seconds): the person touches the thumb to each finger in turn, once, firmly.
`PinchCalibration.observe` takes every frame's person distances; `contact_distances()` gives each finger's
smallest distance plus a margin (3 mm), the contact distance for that person (fingers not pinched keep the
default, 10 mm for `mediapipe21`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from shared.algorithms.fitting.fit_kernel import digit_tip, solve_spd, tip_and_jacobian
from shared.core.errors import MessageError, ParameterError
from shared.models.human.chains import ChainGeometry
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

    `geometry` is the PH's own (`chains.ph_geometry`); `lower`, `upper` (20,) [rad] its joint limits;
    `contact_poses` (4, 20) [rad] a PH pose per finger whose thumb tip touches that finger's tip
    (`shared.models.human.motions.contact_pose`). The IK starts from the fitted angles blended towards the contact pose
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
        settle: float = 1e-3,
    ):
        if not far > 0:
            raise ParameterError(f"far distance {far} m: expected > 0")
        self.geometry, self.lower, self.upper = geometry, lower, upper
        self.contact, self.far = contact_array(contact, far), far
        self.iterations, self.tolerance, self.damping, self.max_step = iterations, tolerance, damping, max_step
        self.settle = settle
        self.contact_poses = np.asarray(contact_poses, dtype=float)  # (4, 20) [rad]
        if self.contact_poses.shape != (4, lower.size):
            raise ParameterError(f"contact poses: expected shape (4, {lower.size}), got {self.contact_poses.shape}")

        self._bases = geometry.bases.tolist()
        self._lengths = geometry.lengths.tolist()
        self._lo, self._hi = lower.tolist(), upper.tolist()
        self._poses = self.contact_poses.tolist()
        self._contact = self.contact.tolist()

    def with_contact(self, contact: float | np.ndarray) -> PinchStage:
        """The same stage with other contact distances [m]."""
        return PinchStage(
            self.geometry,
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
        out = self._run(np.asarray(q, dtype=float).tolist(), np.asarray(human_distance, dtype=float).tolist())
        q_out, distance, natural, active, steps = out
        return PinchResult(np.array(q_out), np.array(distance), np.array(natural), np.array(active), steps)

    def apply_floats(
        self, q: list[float], human_distance: list[float], tips: list[tuple[float, float, float]] | None = None
    ) -> tuple[list[float], list[float], list[bool]]:
        """`apply` on plain lists: the joints (20) [rad], the PH distances after the stage (4) [m], moved fingers.
        `tips`: the PH's five tips [m] at `q` when the caller has them (the fitter's kernels do)."""
        q_out, distance, _, active, _ = self._run(q, human_distance, tips)
        return q_out, distance, active

    def _tips(self, q: list[float]) -> list[tuple[float, float, float]]:
        bases, lengths = self._bases, self._lengths
        return [digit_tip(q[4 * c : 4 * c + 4], bases[c], lengths[c], c == 0) for c in range(5)]

    def _solve_dual(self, tt: list[list[float]], finger: list, err: list[float]) -> list[float]:
        """y of (J Jᵀ + λI) y = −err over n fingers, the 3n×3n matrix written out (blocks: thumb Gram `tt`, plus
        the finger's own on the diagonal)."""
        n, damping = len(finger), self.damping
        m = [[0.0] * (3 * n) for _ in range(3 * n)]
        for i in range(n):
            ff = _gram(finger[i][1])
            for r in range(3):
                row = m[3 * i + r]
                for k in range(n):
                    row[3 * k : 3 * k + 3] = tt[r]
                for s_ in range(3):
                    row[3 * i + s_] += ff[r][s_]
                row[3 * i + r] += damping
        return solve_spd(m, [-e for e in err], list(range(3 * n)))

    def _run(self, q: list[float], human: list[float], tips: list[tuple[float, float, float]] | None = None):
        tips = self._tips(q) if tips is None else list(tips)
        vec = [[t[0] - tips[0][0], t[1] - tips[0][1], t[2] - tips[0][2]] for t in tips[1:]]
        natural = [math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) for v in vec]
        far = self.far
        active = [d < far for d in human]
        if not any(active):
            return q, natural, natural, active, 0
        fingers = [i + 1 for i in range(4) if active[i]]  # digit indices
        n = len(fingers)
        weight = [min(max((d - c) / (far - c), 0.0), 1.0) for d, c in zip(human, self._contact)]
        goal = [[weight[f - 1] * x for x in vec[f - 1]] for f in fingers]  # wanted finger tip − thumb tip [m]
        q = list(q)
        poses = self._poses
        for f in fingers:  # start each moved finger towards its contact pose, the thumb towards the nearest's
            pull, pose = 1.0 - weight[f - 1], poses[f - 1]
            for k in range(4 * f, 4 * f + 4):
                q[k] += pull * (pose[k] - q[k])
        closest = min(range(4), key=weight.__getitem__)
        pull, pose = 1.0 - weight[closest], poses[closest]
        for k in range(4):
            q[k] += pull * (pose[k] - q[k])
        cols = [0, 1, 2, 3] + [k for f in fingers for k in range(4 * f, 4 * f + 4)]
        lo, hi = self._lo, self._hi
        bases, lengths = self._bases, self._lengths
        tolerance, damping, max_step = self.tolerance, self.damping, self.max_step
        steps, settled, settle = 0, False, self.settle
        while True:
            thumb_tip, jt = tip_and_jacobian(q[0:4], bases[0], lengths[0], True)
            finger = [tip_and_jacobian(q[4 * f : 4 * f + 4], bases[f], lengths[f], False) for f in fingers]
            tx, ty, tz = thumb_tip
            err = []
            for (tip, _), g in zip(finger, goal):
                err += [tip[0] - tx - g[0], tip[1] - ty - g[1], tip[2] - tz - g[2]]
            if steps == self.iterations or settled or max(map(abs, err)) < tolerance:
                break
            # Rows of block i: [−J_thumb, 0 …, J_finger_i, 0 …]; (J Jᵀ + λI) y = −err, step = Jᵀ y.
            tt = _gram(jt)
            if n == 1:
                ff = _gram(finger[0][1])
                m = [[tt[r][s_] + ff[r][s_] for s_ in range(3)] for r in range(3)]
                m[0][0] += damping
                m[1][1] += damping
                m[2][2] += damping
                y = solve_spd(m, [-err[0], -err[1], -err[2]], [0, 1, 2])
                y0, y1, y2 = y
            else:
                pair = _solve_pair(tt, _gram(finger[0][1]), _gram(finger[1][1]), damping, err) if n == 2 else None
                y = self._solve_dual(tt, finger, err) if pair is None else pair
                y0, y1, y2 = (sum(y[3 * i + r] for i in range(n)) for r in range(3))
            (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3) = jt
            step = [-(a0 * y0 + b0 * y1 + c0 * y2), -(a1 * y0 + b1 * y1 + c1 * y2)]
            step += [-(a2 * y0 + b2 * y1 + c2 * y2), -(a3 * y0 + b3 * y1 + c3 * y2)]
            for i in range(n):
                (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3) = finger[i][1]
                z0, z1, z2 = y[3 * i : 3 * i + 3]
                step += [a0 * z0 + b0 * z1 + c0 * z2, a1 * z0 + b1 * z1 + c1 * z2]
                step += [a2 * z0 + b2 * z1 + c2 * z2, a3 * z0 + b3 * z1 + c3 * z2]
            biggest = max(map(abs, step))
            if biggest > max_step:  # a trust region: far tips would otherwise overshoot
                scale = max_step / biggest
                step = [x * scale for x in step]
            moved = 0.0  # the largest joint motion of this step, after the limits
            for k, dx in zip(cols, step):
                old = q[k]
                new = old + dx
                if new < lo[k]:
                    new = lo[k]
                elif new > hi[k]:
                    new = hi[k]
                q[k] = new
                if new - old > moved:
                    moved = new - old
                elif old - new > moved:
                    moved = old - new
            settled = moved < settle
            steps += 1
        # The tips at the final q: the loop's own (thumb and moved fingers), the others did not move.
        for f, (tip, _) in zip(fingers, finger):
            tips[f] = tip
        distance = [math.dist(thumb_tip, t) for t in tips[1:]]
        return q, distance, natural, active, steps


def _solve_pair(
    t: list[list[float]], f1: list[list[float]], f2: list[list[float]], damping: float, err: list[float]
) -> list[float] | None:
    """y of the two-finger dual system [[T + F1 + λI, T], [T, T + F2 + λI]] y = −err by its Schur complement in
    3×3 blocks (T the thumb's Gram matrix, F_i the fingers'): A = T + F1 + λI, S = T + F2 + λI − T A⁻¹ T,
    y2 = S⁻¹(b2 − T A⁻¹ b1), y1 = A⁻¹ b1 − A⁻¹ T y2. None when a pivot vanishes (the caller solves the 6×6)."""
    (t00, t01, t02), (_, t11, t12), (_, _, t22) = t
    a00, a01, a02 = t00 + f1[0][0] + damping, t01 + f1[0][1], t02 + f1[0][2]
    a11, a12, a22 = t11 + f1[1][1] + damping, t12 + f1[1][2], t22 + f1[2][2] + damping
    c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
    det = a00 * c00 + a01 * c01 + a02 * c02
    if not det > 1e-30:
        return None
    c11, c12, c22 = (a00 * a22 - a02 * a02) / det, (a01 * a02 - a00 * a12) / det, (a00 * a11 - a01 * a01) / det
    c00, c01, c02 = c00 / det, c01 / det, c02 / det  # A⁻¹
    # P = A⁻¹ T (rows), then T P = T A⁻¹ T (symmetric)
    p00, p01, p02 = (
        c00 * t00 + c01 * t01 + c02 * t02,
        c00 * t01 + c01 * t11 + c02 * t12,
        c00 * t02 + c01 * t12 + c02 * t22,
    )
    p10, p11, p12 = (
        c01 * t00 + c11 * t01 + c12 * t02,
        c01 * t01 + c11 * t11 + c12 * t12,
        c01 * t02 + c11 * t12 + c12 * t22,
    )
    p20, p21, p22 = (
        c02 * t00 + c12 * t01 + c22 * t02,
        c02 * t01 + c12 * t11 + c22 * t12,
        c02 * t02 + c12 * t12 + c22 * t22,
    )
    s00 = t00 + f2[0][0] + damping - (t00 * p00 + t01 * p10 + t02 * p20)
    s01 = t01 + f2[0][1] - (t00 * p01 + t01 * p11 + t02 * p21)
    s02 = t02 + f2[0][2] - (t00 * p02 + t01 * p12 + t02 * p22)
    s11 = t11 + f2[1][1] + damping - (t01 * p01 + t11 * p11 + t12 * p21)
    s12 = t12 + f2[1][2] - (t01 * p02 + t11 * p12 + t12 * p22)
    s22 = t22 + f2[2][2] + damping - (t02 * p02 + t12 * p12 + t22 * p22)
    b0, b1, b2, b3, b4, b5 = (-e for e in err)
    u0, u1, u2 = c00 * b0 + c01 * b1 + c02 * b2, c01 * b0 + c11 * b1 + c12 * b2, c02 * b0 + c12 * b1 + c22 * b2
    r0 = b3 - (t00 * u0 + t01 * u1 + t02 * u2)
    r1 = b4 - (t01 * u0 + t11 * u1 + t12 * u2)
    r2 = b5 - (t02 * u0 + t12 * u1 + t22 * u2)
    k00, k01, k02 = s11 * s22 - s12 * s12, s02 * s12 - s01 * s22, s01 * s12 - s02 * s11
    det = s00 * k00 + s01 * k01 + s02 * k02
    if not det > 1e-30:
        return None
    k11, k12, k22 = s00 * s22 - s02 * s02, s01 * s02 - s00 * s12, s00 * s11 - s01 * s01
    y3 = (k00 * r0 + k01 * r1 + k02 * r2) / det
    y4 = (k01 * r0 + k11 * r1 + k12 * r2) / det
    y5 = (k02 * r0 + k12 * r1 + k22 * r2) / det
    y0 = u0 - (p00 * y3 + p01 * y4 + p02 * y5)
    y1 = u1 - (p10 * y3 + p11 * y4 + p12 * y5)
    y2 = u2 - (p20 * y3 + p21 * y4 + p22 * y5)
    return [y0, y1, y2, y3, y4, y5]


def _gram(j: list[list[float]]) -> list[list[float]]:
    """J Jᵀ (3×3) of a 3×4 tip Jacobian."""
    (a0, a1, a2, a3), (b0, b1, b2, b3), (c0, c1, c2, c3) = j
    ab = a0 * b0 + a1 * b1 + a2 * b2 + a3 * b3
    ac = a0 * c0 + a1 * c1 + a2 * c2 + a3 * c3
    bc = b0 * c0 + b1 * c1 + b2 * c2 + b3 * c3
    return [
        [a0 * a0 + a1 * a1 + a2 * a2 + a3 * a3, ab, ac],
        [ab, b0 * b0 + b1 * b1 + b2 * b2 + b3 * b3, bc],
        [ac, bc, c0 * c0 + c1 * c1 + c2 * c2 + c3 * c3],
    ]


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
