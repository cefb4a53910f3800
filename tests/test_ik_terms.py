"""The IK's terms lowered into the one structure its kernel takes: the hand's tree, finger joints, limits and frame as
the mapper's IK holds them, every array in the kernel's one compiled signature (C-contiguous float64, writable),
an absent posture as a zero weight; a frame solved with and without a posture through one compiled signature."""

from __future__ import annotations

import numpy as np

from shared.algorithms.mapping import Mapper, hybrid_kernel, ik_kernel, resolve_parameters
from shared.algorithms.mapping.ik import ACTIVE_SET_PASSES, STALL, THUMB_WEIGHT, FingertipIK, ik_settings
from shared.algorithms.mapping.ik_terms import (
    FingertipOrientations,
    FingertipPositions,
    IKProblem,
    JointLimits,
    PostureTask,
    ThumbCoupling,
    lower,
    no_posture,
)
from shared.algorithms.mapping.mapper import POSTURE_WEIGHT, TASK_WEIGHT_EPS, TASK_WEIGHT_MIN
from shared.models.hands import load_hand
from shared.models.hands.tree import KinematicTree
from shared.models.human.motions import tip_to_tip


def _is_kernel_array(a: np.ndarray) -> bool:
    return a.dtype == np.float64 and a.flags.c_contiguous and a.flags.writeable


def _frame(ik: FingertipIK) -> tuple[np.ndarray, FingertipPositions, np.ndarray, FingertipOrientations]:
    """A frame as the mapper hands it over, but with inputs the kernel would compile another signature for: a
    read-only q0, strided bases, float32 coupling and weights, an int orientation weight."""
    hand = ik.hand
    n_f = len(hand.fingers)
    q0 = hand.mid_range()
    q0.setflags(write=False)
    base = np.zeros((n_f, 6))[:, ::2]  # (F, 3) strided
    base[:] = 0.05
    active = np.zeros(n_f, dtype=bool)
    active[[ik.thumb, (ik.thumb + 1) % n_f]] = True
    coupling = np.zeros(n_f, dtype=np.float32)
    coupling[(ik.thumb + 1) % n_f] = 1.0
    rotation = np.tile(np.eye(3), (n_f, 1, 1))
    return (
        q0,
        FingertipPositions(active, base, np.ones(n_f, dtype=np.float32)),
        coupling,
        FingertipOrientations(rotation, 1),
    )


def test_terms_lower_to_the_kernels_arrays() -> None:
    hand = load_hand("allegro")
    ik = FingertipIK(hand)
    n_f, nq = len(hand.fingers), hand.nq
    q0, positions, coupling, orientations = _frame(ik)
    problem = lower(
        ik.tree,
        ik.fingers,
        ik.frame,
        JointLimits(ik.lower, ik.upper, 0.05),
        q0,
        positions,
        ThumbCoupling(coupling, ik.thumb),
        orientations,
        no_posture(q0, n_f),
    )
    assert isinstance(problem, IKProblem) and isinstance(problem.tree, KinematicTree)
    assert problem.tree is ik.tree  # the hand's parts are shared, not copied per frame
    # The finger joints: finger f's actuated joints, in the hand's canonical order, as the hand names them.
    cols, start = problem.fingers
    assert cols.dtype == np.int64 and start.dtype == np.int64 and start.shape == (n_f + 1,)
    for f, name in enumerate(hand.fingers):
        assert list(cols[start[f] : start[f + 1]]) == list(hand.finger_joint_index[name])
    assert start[-1] == len(cols) == nq
    # The tree: the joints' arrays that `forward` takes, the tips' that `tip_pose` takes, one tip per finger.
    joints, tips = problem.tree
    n_joints = len(joints.parent)
    assert joints.rotation.shape == (n_joints, 3, 3) and joints.position.shape == (n_joints, 3)
    assert joints.source.dtype == np.int64 and joints.parent.dtype == np.int64
    assert tips.joint.shape == (n_f,) and tips.rotation.shape == (n_f, 3, 3) and tips.position.shape == (n_f, 3)
    # The frame, the limits, the per-frame terms: shapes, and as the kernel's one compiled signature takes them.
    assert problem.frame.rotation.shape == (3, 3) and problem.frame.origin.shape == (3,)
    np.testing.assert_array_equal(problem.limits.lower, hand.lower)
    np.testing.assert_array_equal(problem.limits.upper, hand.upper)
    assert type(problem.limits.frame_step) is float and problem.limits.frame_step == 0.05
    np.testing.assert_array_equal(problem.q0, q0)
    assert problem.positions.active.dtype == np.bool_ and problem.positions.base.shape == (n_f, 3)
    np.testing.assert_array_equal(problem.positions.base, 0.05)
    assert problem.positions.weight.shape == (n_f,)
    assert problem.coupling.coupling.shape == (n_f,) and type(problem.coupling.thumb) is int
    assert problem.orientations.rotation.shape == (n_f, 3, 3) and type(problem.orientations.weight) is float
    # No posture: a zero weight everywhere (which the kernel skips), q0 as the unread posture.
    np.testing.assert_array_equal(problem.posture.weight, np.zeros(n_f))
    np.testing.assert_array_equal(problem.posture.posture, q0)
    arrays = [
        *problem.frame,
        problem.limits.lower,
        problem.limits.upper,
        problem.q0,
        problem.positions.base,
        problem.positions.weight,
        problem.coupling.coupling,
        problem.orientations.rotation,
        *problem.posture,
        *(a for a in (*joints, *tips) if a.dtype.kind == "f"),
    ]
    assert all(_is_kernel_array(a) for a in arrays)


def test_settings_are_the_modules_constants_and_the_mappings_parameters() -> None:
    settings = ik_settings(1e-5, 1e-4, 2)
    assert (settings.damping, settings.tolerance, settings.max_iterations) == (1e-5, 1e-4, 2)
    assert (settings.stall, settings.thumb_weight, settings.active_set_passes) == (STALL, THUMB_WEIGHT, 4)
    assert type(settings.max_iterations) is int and type(settings.active_set_passes) is type(ACTIVE_SET_PASSES)


def test_a_frame_with_and_without_posture_solves_through_one_signature() -> None:
    hand = load_hand("allegro")
    ik = FingertipIK(hand)
    q0, positions, coupling, orientations = _frame(ik)
    settings = ik_settings(1e-5, 1e-4, 4)
    without = ik.solve(q0, positions, coupling, orientations, settings, frame_step=0.05)
    posture = PostureTask(hand.neutral(), np.full(len(hand.fingers), 0.3))
    with_posture = ik.solve(q0, positions, coupling, orientations, settings, frame_step=0.05, posture=posture)
    assert len(ik_kernel.solve_tuples.signatures) == 1
    still = np.concatenate(
        [hand.finger_joint_index[name] for f, name in enumerate(hand.fingers) if not positions.active[f]]
    )
    for r in (without, with_posture):
        assert np.all(np.abs(r.q - q0) <= 0.05 + 1e-12) and np.all(r.q >= hand.lower) and np.all(r.q <= hand.upper)
        np.testing.assert_array_equal(r.q[still], q0[still])  # an inactive finger keeps q0 exactly
    assert not np.array_equal(without.q, with_posture.q)  # the posture took part


def test_the_mappers_compiled_lowering_solves_the_terms_as_lowered_in_python() -> None:
    """`hybrid_kernel.hybrid_ik` (the mapper's per-frame IK: inputs, terms and solve in one compiled call) returns
    what `FingertipIK.solve` returns for the same inputs wrapped in the terms in Python, bit for bit, over a
    tip-to-tip motion, with and without a warm start, through one compiled signature."""
    ph, th = load_hand("paradigmatic"), load_hand("allegro")
    mapper = Mapper(ph, th, resolve_parameters(th.config.mapping, {"mode": "distance"}))
    motion = tip_to_tip(ph, ("index", "middle", "ring"))
    ik, fingers = mapper.ik, mapper.ik.fingers
    settings = ik_settings(mapper.params.ik_damping, mapper.params.ik_tolerance, mapper.params.ik_max_iterations)
    warm, solved = None, 0
    for t in np.linspace(0.0, motion.duration, 120):
        q_ph = motion(float(t))
        q_q = mapper.joint_map(q_ph)
        ph_pos, ph_rot = mapper.ph_tips.poses(q_ph)
        k = mapper.gains(ph_pos)
        if not (k > 0.0).any():
            continue
        thumb_target, offsets = mapper.targets(ph_pos, k)
        compiled = mapper._ik(q_q, ph_pos, ph_rot, k, thumb_target, offsets, warm)
        th_pos, th_rot = mapper.th_tips.poses(q_q)
        q0, base, coupling, rotation, posture_weight, task_weight = hybrid_kernel.hybrid_inputs(
            q_q, th_pos, th_rot, ph_pos, ph_rot, k, np.asarray(thumb_target, dtype=float), offsets,
            mapper._sources, mapper._thumb, mapper._ph_thumb, q_q if warm is None else warm, warm is not None,
            *fingers, POSTURE_WEIGHT, TASK_WEIGHT_EPS, TASK_WEIGHT_MIN,
        )  # fmt: skip
        python = ik.solve(
            q0,
            FingertipPositions(k > 0.0, base, task_weight),
            coupling,
            FingertipOrientations(rotation, mapper.params.orientation_weight),
            settings,
            frame_step=mapper.params.ik_frame_step,
            posture=PostureTask(q_q, posture_weight),
        )
        for a, b in zip(compiled, python):
            np.testing.assert_array_equal(a, b)
        warm, solved = compiled.q, solved + 1
    assert solved > 20
    assert len(hybrid_kernel.hybrid_ik.signatures) == 1
