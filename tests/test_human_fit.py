"""The keypoint fit (shared.algorithms.fitting): kinematics, recovering known PH poses, mirroring, pinches."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.fitting.filters import OneEuroFilter
from shared.algorithms.fitting.fit import FITTED_POINTS, KeypointFitter
from shared.algorithms.fitting.fit_kernel import clamp_start, limited_step, start_angles
from shared.algorithms.fitting.pinch import (
    FINGERS,
    PinchCalibration,
    calibrate_contact,
    pinch_weight,
)
from shared.models.hands import load_hand
from shared.models.hands.tree import kernel_array
from shared.models.human.chains import ph_geometry
from shared.models.human.geometry import LengthCalibration
from shared.models.human.keypoint_files import load_keypoints
from shared.models.human.layouts import DIGIT_POINTS, TIPS
from shared.models.human.motions import contact_pose
from tests.reference.chains import chain_points, chain_points_and_jacobian
from tests.reference.fit_steps import reference_fit

DATA = Path(__file__).parent / "data" / "human"
KEYPOINTS = DATA / "keypoints_mediapipe.npz"


@pytest.fixture(scope="module")
def ph():
    return load_hand("paradigmatic")


@pytest.fixture(scope="module")
def geometry(ph):
    return ph_geometry(ph)


def ph_keypoints(q: np.ndarray, geometry, scale: float = 1.0) -> np.ndarray:
    """(21, 3) mediapipe21 points of the PH at `q` [m], hand frame: wrist 96 mm behind the middle MCP."""
    points = np.empty((21, 3))
    middle = geometry.bases[2]
    points[0] = middle - [0.0, 0.096, 0.0]
    points[DIGIT_POINTS[:, 0]] = geometry.bases
    points[DIGIT_POINTS[:, 1:]] = chain_points(q, geometry)
    return points * scale


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    m, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return m * np.sign(np.linalg.det(m))


def inner_pose(ph, rng: np.random.Generator) -> np.ndarray:
    """A random PH pose away from the limits (where a fit can be exact) and from the thumb's IP gimbal."""
    lo, hi = ph.lower, ph.upper
    q = rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo))
    q[0] = rng.uniform(-0.8, 0.6)
    q[3] = rng.uniform(-0.3, 0.3)
    return q


def test_chain_kinematics_match_pinocchio(ph, geometry):
    rng = np.random.default_rng(1)
    for _ in range(30):
        q = rng.uniform(ph.lower, ph.upper)
        np.testing.assert_allclose(chain_points(q, geometry)[:, 2], ph.tip_positions(q), atol=1e-7)
    q = rng.uniform(ph.lower, ph.upper)
    points, jac = chain_points_and_jacobian(q, geometry)
    np.testing.assert_allclose(points, chain_points(q, geometry))
    for j in range(20):
        dq = np.zeros(20)
        dq[j] = 1e-6
        numeric = (chain_points(q + dq, geometry) - chain_points(q - dq, geometry)) / 2e-6
        np.testing.assert_allclose(jac[j // 4, :, :, j % 4], numeric[j // 4], atol=1e-7)


@pytest.mark.parametrize("scale", [1.0, 1.2])
def test_fit_recovers_known_poses(ph, geometry, scale):
    rng = np.random.default_rng(2)
    # Unrelated poses frame after frame: each from the closed-form start (a warm start is for a continuous stream).
    fitter = KeypointFitter(ph, calibration_frames=1, pinch=False, iterations=3, warm_start=False)
    fitter.calibration.set(geometry.lengths * scale)
    for _ in range(20):
        q = inner_pose(ph, rng)
        rot, shift = random_rotation(rng), rng.normal(size=3)
        points = ph_keypoints(q, geometry, scale) @ rot.T + shift
        result = fitter.fit(points)
        np.testing.assert_allclose(result.q_fit, q, atol=1e-4)
        assert result.residual.max() < 1e-6


def test_warm_started_fit_follows_a_moving_hand(ph, geometry):
    """A continuous motion (30 Hz steps between random poses): warm-started from the previous frame, the default
    one Gauss–Newton step a frame tracks the poses."""
    rng = np.random.default_rng(7)
    fitter = KeypointFitter(ph, calibration_frames=1, pinch=False)
    fitter.calibration.set(geometry.lengths * 1.1)
    rot, shift = random_rotation(rng), rng.normal(size=3)
    poses = [inner_pose(ph, rng) for _ in range(4)]
    errors = []
    for a, b in itertools.pairwise(poses):
        for s in np.linspace(0.0, 1.0, 20, endpoint=False):  # ~0.05 rad a frame per joint
            q = a + s * (b - a)
            result = fitter.fit(ph_keypoints(q, geometry, 1.1) @ rot.T + shift)
            errors.append(np.abs(result.q_fit - q).max())
    assert max(errors) < 0.01  # [rad] one step behind a 0.05 rad/frame motion at most
    assert np.median(errors) < 0.005


def test_fit_is_deterministic(ph):
    rec = load_keypoints(KEYPOINTS)
    runs = []
    for _ in range(2):
        fitter = KeypointFitter(ph)
        runs.append(np.array([fitter.fit(p, t).q for p, t in zip(rec.points[:80], rec.times[:80])]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_fit_with_noise_and_calibration(ph, geometry):
    rng = np.random.default_rng(3)
    fitter = KeypointFitter(ph, pinch=False)
    errors, residuals = [], []
    for _ in range(60):
        q = inner_pose(ph, rng)
        points = ph_keypoints(q, geometry, 1.1) + rng.normal(scale=0.001, size=(21, 3))
        result = fitter.fit(points)
        assert np.all(result.q >= ph.lower) and np.all(result.q <= ph.upper)
        errors.append(np.abs(result.q_fit - q))
        residuals.append(result.residual[FITTED_POINTS])
    assert not KeypointFitter(ph).calibration.done and fitter.calibration.done
    np.testing.assert_allclose(fitter.calibration.lengths, geometry.lengths * 1.1, rtol=0.05)
    assert np.median(errors) < 0.05
    assert np.median(residuals) < 0.002


def test_length_calibration_is_the_running_median_and_set_takes_effect(ph, geometry):
    """The calibration's sorted-list median equals np.median over the frames so far (odd and even counts); known
    lengths set after some frames are the ones the next fit uses."""
    rng = np.random.default_rng(9)
    samples = geometry.lengths * rng.uniform(0.9, 1.1, size=(12, 5, 3))
    calibration = LengthCalibration(12)
    for n, sample in enumerate(samples, 1):
        np.testing.assert_array_equal(calibration.update(sample), np.median(samples[:n], axis=0))
    assert calibration.done and calibration.floats == calibration.lengths.tolist()
    fitter = KeypointFitter(ph, calibration_frames=1)
    points = ph_keypoints(ph.neutral(), geometry)
    fitter.fit(points)
    fitter.calibration.set(geometry.lengths * 1.2)
    scaled = fitter.fit(points)
    np.testing.assert_allclose(  # the fitted chain has the set lengths
        np.linalg.norm(np.diff(scaled.fitted[DIGIT_POINTS[1]], axis=0), axis=1), geometry.lengths[1] * 1.2
    )


def test_left_hand_drives_the_ph_mirrored(ph, geometry):
    rng = np.random.default_rng(4)
    # unrelated poses frame after frame: closed-form starts, which are exact on the PH's own points
    right = KeypointFitter(ph, side="right", calibration_frames=1, pinch=False, warm_start=False)
    left = KeypointFitter(ph, side="left", calibration_frames=1, pinch=False, warm_start=False)
    for _ in range(10):
        q = inner_pose(ph, rng)
        points = ph_keypoints(q, geometry) @ random_rotation(rng).T
        mirrored = points * [1.0, 1.0, -1.0]  # any reflection makes a left hand
        r, lf = right.fit(points), left.fit(mirrored)
        np.testing.assert_allclose(lf.q_fit, r.q_fit, atol=1e-9)
        np.testing.assert_allclose(lf.fitted, mirrored, atol=1e-6)  # fitted points in the input's own frame


def test_fit_stays_within_limits_on_poses_beyond_them(ph, geometry):
    rng = np.random.default_rng(5)
    fitter = KeypointFitter(ph, pinch=False)
    big = ph.upper + 0.5 * (ph.upper - ph.lower)
    for _ in range(20):
        q = rng.uniform(ph.lower, big)
        result = fitter.fit(ph_keypoints(np.minimum(q, ph.upper + 0.3), geometry))
        assert np.all(result.q >= ph.lower - 1e-12) and np.all(result.q <= ph.upper + 1e-12)
        assert np.isfinite(result.residual).all()


# --- pinches ---------------------------------------------------------------------------------------------------


def pinch_sweep(ph, geometry, finger: str, scale: float, steps: int = 60):
    """A person's hand (the PH's structure, `scale`× its size) closing from open to a touch of `finger`."""
    q_open = ph.neutral() + 0.1
    q_touch = np.array(contact_pose(ph.name, finger))
    fitter = KeypointFitter(ph, calibration_frames=1)
    fitter.calibration.set(geometry.lengths * scale)
    out = []
    for s in np.linspace(0.0, 1.0, steps):
        points = ph_keypoints(q_open + s * (q_touch - q_open), geometry, scale)
        out.append(fitter.fit(points))
    return fitter, out


@pytest.mark.parametrize("finger", FINGERS)
@pytest.mark.parametrize("scale", [0.9, 1.15])
def test_pinch_touch_far_and_monotone(ph, geometry, finger, scale):
    fitter, results = pinch_sweep(ph, geometry, finger, scale)
    i = FINGERS.index(finger)
    human = np.array([r.human_distance[i] for r in results])
    ph_d = np.array([r.ph_distance[i] for r in results])
    contact = fitter.pinch_stage.contact[i]
    touching = human <= contact
    assert touching.any() and (human >= 0.040).any()
    assert ph_d[touching].max() <= 0.002
    for r in results:
        if r.human_distance[i] >= 0.040 and not r.pinch_active.any():
            np.testing.assert_array_equal(r.q, r.q_fit)  # far: the fit is left alone
    far = human >= 0.040
    assert ph_d[far].min() > 0.015
    order = np.argsort(human)
    assert np.all(np.diff(ph_d[order]) > -0.0005)  # grows with the person's distance (0.5 mm solver tolerance)
    for r in results:
        assert np.all(r.q >= ph.lower - 1e-12) and np.all(r.q <= ph.upper + 1e-12)


def test_pinch_weight_shape():
    d = np.linspace(0.0, 0.06, 200)
    w = pinch_weight(d, np.full(200, 0.01), 0.04)
    assert np.all(w[d <= 0.01] == 0.0) and np.all(w[d >= 0.04] == 1.0)
    assert np.all(np.diff(w) >= 0.0)
    inside = (d > 0.01) & (d < 0.04)
    np.testing.assert_allclose(w[inside], (d[inside] - 0.01) / 0.03)  # linear: a near-touch stays visibly open


@pytest.mark.parametrize("finger", FINGERS)
def test_pinch_distance_is_linear_between_contact_and_far(ph, geometry, finger):
    """Between contact and far the PH distance is w(d) times the natural one (the IK's 0.5 mm tolerance)."""
    fitter, results = pinch_sweep(ph, geometry, finger, 1.0)
    i = FINGERS.index(finger)
    stage = fitter.pinch_stage
    checked = 0
    for r in results:
        d = r.human_distance[i]
        if stage.contact[i] < d < stage.far:
            natural = stage.apply(r.q_fit, r.human_distance).natural_distance[i]
            expected = pinch_weight(np.array([d]), stage.contact[i : i + 1], stage.far)[0] * natural
            assert abs(r.ph_distance[i] - expected) < 0.001
            checked += 1
    assert checked >= 3


def test_pinch_stage_alone_reproduces_the_fitter(ph, geometry):
    """The stage called on the fit's angles gives the fitter's joints and distances bit for bit (it keeps no
    state), and the moved fingers are those the person brings nearer than `far`."""
    fitter, results = pinch_sweep(ph, geometry, "index", 1.0, steps=20)
    moved = 0
    for r in results:
        if not r.pinch_active.any():
            continue
        out = fitter.pinch_stage.apply(r.q_fit, r.human_distance)
        np.testing.assert_array_equal(out.q, r.q)
        np.testing.assert_array_equal(out.ph_distance, r.ph_distance)
        np.testing.assert_array_equal(out.active, r.human_distance < fitter.pinch_stage.far)
        moved += 1
    assert moved >= 5


def test_pinch_stage_distances_are_the_ph_models(ph, geometry):
    """The stage's distances, before and after, are those of the PH's own model (Pinocchio) at its joints."""
    fitter, results = pinch_sweep(ph, geometry, "little", 1.0, steps=20)
    checked = 0
    for r in results:
        out = fitter.pinch_stage.apply(r.q_fit, r.human_distance)
        for q, distance in ((r.q_fit, out.natural_distance), (out.q, out.ph_distance)):
            tips = ph.forward(q).tip_position
            np.testing.assert_allclose(distance, np.linalg.norm(tips[1:] - tips[0], axis=1), rtol=0, atol=1e-15)
        checked += out.active.any()
    assert checked >= 5


def test_limited_step_holds_the_joints_past_a_limit_and_re_solves_the_others():
    """A step that passes a limit: those joints end at it, the others solve the system with them held (when the
    re-solved step keeps them inside), the joints before `first` stay."""
    rng = np.random.default_rng(6)
    lo, hi = np.array([-0.4, -0.2, 0.0, 0.0]), np.array([0.4, 1.6, 1.9, 1.2])
    checked = 0
    for _ in range(2000):
        first = int(rng.integers(0, 2))
        q = rng.uniform(lo, hi)
        jac = rng.normal(size=(9, 4)) * 0.03
        m = jac.T @ jac + 1e-6 * np.eye(4)
        g = rng.normal(size=4) * 1e-3
        g[:first] = 0.0
        step = np.zeros(4)
        step[first:] = np.linalg.solve(m[first:, first:], g[first:]) * rng.uniform(1.0, 30.0)
        past = [k for k in range(first, 4) if not lo[k] <= q[k] - step[k] <= hi[k]]
        if not past:
            continue
        out = q.copy()
        limited_step(out, step.copy(), m, g, lo, hi, first)
        assert np.all((out >= lo) & (out <= hi))
        np.testing.assert_array_equal(out[:first], q[:first])
        for k in past:
            assert out[k] == pytest.approx(lo[k] if q[k] - step[k] < lo[k] else hi[k], rel=0, abs=1e-15)
        free = [k for k in range(first, 4) if k not in past]
        if free and np.all((out[free] > lo[free]) & (out[free] < hi[free])):
            d = q - out
            np.testing.assert_allclose(m[np.ix_(free, range(first, 4))] @ d[first:], g[free], rtol=1e-9, atol=1e-15)
            checked += 1
    assert checked > 200


def test_pinch_calibration():
    cal = PinchCalibration()
    for d in ([0.05, 0.06, 0.07, 0.08], [0.006, 0.05, 0.06, 0.07], [0.03, 0.012, 0.05, 0.004], [0.05] * 4):
        cal.observe(np.array(d))
    contact = cal.contact_distances()
    np.testing.assert_allclose(contact, [0.009, 0.015, 0.010, 0.007])  # ring never pinched: the default


def test_pinch_calibration_from_a_recording(ph):
    """`calibrate_contact` on keypoints takes the fit's own person distances, skips frames that fail the checks."""
    points = load_keypoints(KEYPOINTS).points[:200].copy()
    points[5] = np.nan  # no hand
    points[6] *= 10.0  # bones far too long
    fitter, expected = KeypointFitter(ph), PinchCalibration()
    for i, frame in enumerate(points):
        if i not in (5, 6):
            expected.observe(fitter.fit(frame).human_distance)
    contact = calibrate_contact(points)
    np.testing.assert_allclose(contact, expected.contact_distances(), rtol=1e-12)
    mirrored = calibrate_contact(points * [-1.0, 1.0, 1.0], side="left")
    np.testing.assert_allclose(mirrored, contact, rtol=1e-12)
    assert KeypointFitter(ph, contact_distance=contact).pinch_stage.contact.tolist() == contact.tolist()


# --- filter ----------------------------------------------------------------------------------------------------


def test_one_euro_reduces_jitter_and_keeps_lag_under_a_frame():
    rng = np.random.default_rng(6)
    rate = 30.0
    t = np.arange(300) / rate
    still = 0.1 + rng.normal(scale=0.002, size=(300, 21, 3))
    filt = OneEuroFilter()
    out = np.array([filt(x, ti) for x, ti in zip(still, t)])
    raw_step = np.linalg.norm(np.diff(still[50:], axis=0), axis=2).mean()
    filtered_step = np.linalg.norm(np.diff(out[50:], axis=0), axis=2).mean()
    assert raw_step / filtered_step >= 3.0
    # A hand moving at 0.3 m/s: the filtered points trail by less than one frame's motion.
    moving = 0.3 * t[:, None, None] * np.ones((300, 21, 3)) / np.sqrt(3)
    filt.reset()
    out = np.array([filt(x, ti) for x, ti in zip(moving, t)])
    lag = np.linalg.norm(moving[100:] - out[100:], axis=2).mean() / 0.3  # [s]
    assert lag <= 1.0 / rate


def test_one_euro_parameters_are_checked():
    from shared.core.errors import ParameterError

    with pytest.raises(ParameterError, match="min_cutoff"):
        OneEuroFilter(min_cutoff=0.0)
    with pytest.raises(ParameterError, match="beta"):
        OneEuroFilter(beta=-1.0)


# --- real keypoints --------------------------------------------------------------------------------------------


def test_real_keypoints_fit(ph):
    rec = load_keypoints(KEYPOINTS)
    assert rec.points.shape == (621, 21, 3) and rec.rate_hz == 30.0
    filt, fitter = OneEuroFilter(), KeypointFitter(ph)
    human, ph_d = [], []
    for p, t in zip(rec.points, rec.times):
        result = fitter.fit(filt(p, t), t)
        assert np.isfinite(result.q).all() and np.isfinite(result.residual).all()
        assert np.all(result.q >= ph.lower - 1e-12) and np.all(result.q <= ph.upper + 1e-12)
        human.append(result.human_distance)
        ph_d.append(result.ph_distance)
    human, ph_d = np.array(human), np.array(ph_d)
    little = FINGERS.index("little")
    assert human[:, little].min() < 0.010  # the clip's one real touch …
    assert ph_d[:, little].min() <= 0.002  # … is a PH touch
    assert np.all(ph_d[human[:, 0] >= 0.040, 0] > 0.015)


def test_real_keypoints_tips_match_layout():
    rec = load_keypoints(KEYPOINTS)
    tips = rec.points[:, TIPS]
    d = np.linalg.norm(tips[:, 1:] - tips[:, :1], axis=2)
    assert d.min() > 0.003  # sanity: tips are distinct points


def test_real_keypoints_fit_is_the_reference_chains(ph, geometry):
    """On the clip, the compiled fit's points, residuals and PH distances are the numpy reference chains' at its
    angles (person's lengths, the frame's bases); without the pinch stage the PH distances are its tips'."""
    rec = load_keypoints(KEYPOINTS)
    filt, fitter = OneEuroFilter(), KeypointFitter(ph, pinch=False)
    for i, (p, t) in enumerate(zip(rec.points, rec.times)):
        smooth = filt(p, t)
        r = fitter.fit(smooth, t)
        if i % 7:
            continue
        palm = (smooth - r.palm_origin) @ r.palm_rotation
        fitted = (r.fitted - r.palm_origin) @ r.palm_rotation
        lengths = fitter.calibration.lengths
        reference = chain_points(r.q_fit, type(geometry)(palm[DIGIT_POINTS[:, 0]], lengths))
        np.testing.assert_allclose(fitted[DIGIT_POINTS[:, 1:]], reference, rtol=0, atol=1e-12)
        np.testing.assert_allclose(r.residual, np.linalg.norm(fitted - palm, axis=1), rtol=0, atol=1e-12)
        tips = chain_points(r.q_fit, geometry)[:, 2]
        np.testing.assert_allclose(r.ph_distance, np.linalg.norm(tips[1:] - tips[0], axis=1), rtol=0, atol=1e-12)


def test_real_keypoints_cold_fit_is_the_reference_steps(ph):
    """Every frame of the clip from the closed-form start (no warm start): the compiled steps give the numpy
    reference's (`tests/reference/fit_steps.py`, on the reference chains) to round-off, for 1 and 3 steps."""
    rec = load_keypoints(KEYPOINTS)
    for iterations in (1, 3):
        fitter = KeypointFitter(ph, iterations=iterations, warm_start=False, pinch=False)
        previous = ph.neutral()
        worst = 0.0
        for p, t in list(zip(rec.points, rec.times))[::3]:
            r = fitter.fit(p, t)
            palm = kernel_array((p - r.palm_origin) @ r.palm_rotation)
            start = np.empty(20)
            for c, ib in enumerate(DIGIT_POINTS[:, 0]):
                digit = slice(4 * c, 4 * c + 4)
                start_angles(palm[ib], palm[ib + 1], palm[ib + 2], palm[ib + 3], c == 0, previous[4 * c], start[digit])
                clamp_start(start[digit], ph.lower[digit], ph.upper[digit], c == 0)
            lengths = fitter.calibration.lengths
            reference = reference_fit(start, palm, lengths, ph.lower, ph.upper, iterations, fitter.damping)
            worst = max(worst, np.abs(r.q_fit - reference).max())
            previous = r.q_fit
        assert worst < 1e-12
