"""Contact accuracy and smoothness of the mapped command, per target hand.

- Round trip per TH pair: the PH pinch (the PH tips really meet) → mapped → the commanded TH tips come within
  2 mm of the closest the pair can reach over its whole joint space (`shared.algorithms.mapping.reach`: ~0 where the
  tips
  can meet, 11.9 mm for dlr_hit2 little). That is the project's contract (issues 18 and 19: "TH commanded tips
  ≤ 2 mm beyond the closest that TH can reach"). It was 1 mm on reachable pairs until ubhand4 little, in workspace
  mode, settled at 1.108 mm: its PH contact point lies just outside the PH thumb–little hull H, in the transition
  band, so k = 0.988 there, and the IK's posture pull towards the joint map as k falls below 1 (since
  2026-12-16; 0.85 mm before it) holds the tips 1.1 mm apart, with any numpy/scipy.
- Joint-step bound: per frame, max |Δq_TH| ≤ C_STEP · max |Δq_PH| + ik_frame_step (8 × PH step + 0.05 rad), for
  frames at 300 Hz and above (the source's rates; the graph runs at 500 Hz by default). Below that a frame can
  be too coarse for the transition: in workspace mode on ubhand4 at 170 Hz k falls from 1 to 0 in ~20 frames,
  the IK moves at its trust region and catches up the joint map by up to 0.24 rad beyond the bound at k = 0.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.algorithms.mapping.reach import closest_approach
from shared.models.hands import load_hand
from shared.models.human.motions import APPROACH, HOLD, PH_TOUCH, tip_to_tip

pytestmark = pytest.mark.slow

REACH_MARGIN_MM = 2.0  # [mm] the commanded TH tips' gap beyond the pair's closest approach (issues 18/19)
FRAME_RATE_HZ = 300  # [Hz] the lowest frame rate the bound is promised for
C_STEP = 8.0  # [-] TH joints move at most this many times the PH's largest joint step, plus one trust region
PAIRS = [
    (hand, finger)
    for hand, fingers in {
        "allegro": ("index", "middle", "ring"),
        "ubhand4": ("index", "middle", "ring", "little"),
        "three_finger": ("index", "middle"),
        "dlr_hit2": ("index", "middle", "ring", "little"),
    }.items()
    for finger in fingers
]


@pytest.fixture(scope="module")
def primary():
    return load_hand("paradigmatic")


@pytest.fixture(scope="module")
def mappers(primary):
    cache: dict[str, Mapper] = {}

    def get(hand: str) -> Mapper:
        if hand not in cache:
            th = load_hand(hand)
            cache[hand] = Mapper(primary, th, resolve_parameters(th.config.mapping, {"mode": "workspace"}))
        return cache[hand]

    return get


@pytest.mark.parametrize(("hand", "finger"), PAIRS, ids=[f"{h}-{f}" for h, f in PAIRS])
def test_pinch_round_trip_tips_meet(primary, mappers, hand: str, finger: str) -> None:
    mapper = mappers(hand)
    th = mapper.target
    source = th.config.finger(finger).source
    motion = tip_to_tip(primary, (source,))
    session = MappingSession(mapper)
    row, src = th.fingers.index(finger), primary.fingers.index(source)
    gaps = []
    for t in np.linspace(0.0, APPROACH + HOLD, 240):
        q_ph = motion(float(t))
        result = session.step(q_ph)
        ph_tips = primary.tip_positions(q_ph)
        if np.linalg.norm(ph_tips[src] - ph_tips[0]) < PH_TOUCH:
            tips = th.tip_positions(result.q)
            gaps.append(float(np.linalg.norm(tips[row] - tips[0])) * 1e3)
    assert gaps, "the PH tips never touched"
    reach_mm = closest_approach(th, finger).distance * 1e3  # ~0, or 11.9 mm (dlr_hit2 little cannot touch)
    assert min(gaps) <= reach_mm + REACH_MARGIN_MM, (
        f"{hand} {finger}: TH gap {min(gaps):.3f} mm while the PH tips touch; closest reachable {reach_mm:.3f} mm"
    )


def test_dlr_little_cannot_reach_the_thumb() -> None:
    """The one pair of the built-in hands whose tips cannot meet anywhere in the joint space."""
    dlr = load_hand("dlr_hit2")
    assert closest_approach(dlr, "little").distance > 0.010
    assert closest_approach(dlr, "ring").distance < 1e-6


@pytest.mark.parametrize("hand", ["ubhand4", "allegro", "dlr_hit2", "three_finger"])
@pytest.mark.parametrize("mode", ["workspace", "distance"])
def test_joint_steps_are_bounded_by_the_primary_motion(primary, hand: str, mode: str) -> None:
    th = load_hand(hand)
    mapper = Mapper(primary, th, resolve_parameters(th.config.mapping, {"mode": mode}))
    opposing = ("index", "middle") if hand == "three_finger" else ("index", "little")
    motion = tip_to_tip(primary, opposing)
    session = MappingSession(mapper)
    eps = mapper.params.ik_frame_step + 1e-12
    prev_th = prev_ph = None
    for t in np.linspace(0.0, motion.duration, round(motion.duration * FRAME_RATE_HZ)):
        q_ph = motion(float(t))
        q = session.step(q_ph).q
        if prev_th is not None:
            step_th, step_ph = np.abs(q - prev_th).max(), np.abs(q_ph - prev_ph).max()
            assert step_th <= C_STEP * step_ph + eps, f"t={t:.3f}: TH step {step_th:.3f} rad, PH {step_ph:.4f} rad"
        prev_th, prev_ph = q, q_ph


def test_session_is_deterministic_and_reset_restarts(primary, mappers) -> None:
    mapper = mappers("dlr_hit2")
    motion = tip_to_tip(primary, ("middle",))
    session = MappingSession(mapper)
    first = [session.step(motion(float(t))) for t in np.linspace(0, 2.0, 80)]
    session.reset()
    second = [session.step(motion(float(t))) for t in np.linspace(0, 2.0, 80)]
    for a, b in zip(first, second):
        assert np.array_equal(a.q, b.q) and np.array_equal(a.k, b.k)
        assert np.array_equal(a.position_residual, b.position_residual)


def test_cartesian_baseline_is_k_one_everywhere(primary) -> None:
    th = load_hand("allegro")
    mapper = Mapper(primary, th, resolve_parameters(th.config.mapping, {"mode": "cartesian"}))
    for q in (primary.mid_range(), primary.neutral()):
        result = mapper.solve(q)
        assert np.all(result.k == 1.0) and result.iterations > 0


@pytest.mark.parametrize("hand", ["paradigmatic", "allegro", "dlr_hit2", "three_finger", "ubhand4"])
def test_per_frame_kinematics_match_the_hand_kinematics(hand: str) -> None:
    """The mapper's own FrameKinematics (its own pinocchio.Data, root-frame reads of some fingers, then their
    Jacobians from the same pass) gives HandKinematics' values exactly."""
    h = load_hand(hand)
    fast = h.frame_kinematics()
    q = np.random.default_rng(1).uniform(h.lower, h.upper)
    ref = h.forward(q)
    pos, rot = fast.poses(q)
    assert np.array_equal(pos, ref.tip_position) and np.array_equal(rot, ref.tip_rotation)
    rows = [0, len(h.fingers) - 1]
    ids = [fast.tip_ids[r] for r in rows]
    root_pos, _ = fast.root_poses(q, ids)
    h.tip_positions(h.neutral())  # the hand's own pinocchio.Data moves on; the per-frame one keeps its pass
    assert np.allclose(fast.to_hand(root_pos), ref.tip_position[rows], rtol=0, atol=1e-15)
    jac = fast.jacobians_to_hand(fast.root_jacobians(ids))
    assert np.allclose(jac, h.tip_jacobians(q)[rows], rtol=0, atol=1e-15)


def test_bad_frame_step_is_rejected() -> None:
    from shared.core.errors import ParameterError

    with pytest.raises(ParameterError, match="ik_frame_step must be > 0"):
        resolve_parameters({}, {"ik_frame_step": 0.0})


PINCH_KEPT_MM = 0.5  # [mm] the step may open a pinch's tip gap by at most this (issue 32)


def test_collision_step_keeps_the_jammed_pinch() -> None:
    """dlr_hit2's little pinch: its ring finger is jammed at its abduction limit, so the little itself must give way
    to clear their bases; the step's pinch metric then moves the thumb with it, and the gap while the PH tips touch
    (`bench mapper`'s figure) stays within PINCH_KEPT_MM of the one without the step (it opened 0.57 mm with the
    joint weights alone)."""
    from shared.apps.bench.mapper import run

    gaps = {on: run("dlr_hit2", "workspace", 5000, collision_step=on)["contact_gap_mm"] for on in (True, False)}
    for finger, without in gaps[False].items():
        assert gaps[True][finger] <= without + PINCH_KEPT_MM, (finger, gaps)
