"""The compiled kernels against Pinocchio: the fingertips' frames and Jacobians of every built-in hand and of the
Shadow hand as downloaded (held wrist, coupled joints), the geodesic blend of the orientation inputs, and the
mapper's IK inputs against their definition in numpy."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.algorithms.mapping.hybrid_kernel import blend
from shared.models.hands import HandKinematics, load_hand, load_hand_config
from shared.models.hands.propose import propose, write_folder
from shared.models.hands.tree import TipKinematics
from shared.models.hands.tree_kernel import tip_jacobian
from shared.models.human.motions import tip_to_tip

SHADOW = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_right.urdf"
BUILTIN = ["paradigmatic", "three_finger", "allegro", "dlr_hit2", "ubhand4"]
TOL = 1e-12  # [m, rad] the kernels compute what Pinocchio computes, to rounding


def _hand(name: str, tmp_path: Path) -> HandKinematics:
    if name != "shadow":
        return load_hand(name)
    return HandKinematics(load_hand_config(write_folder(propose(SHADOW), tmp_path / "shadow")))


@pytest.mark.parametrize("name", [*BUILTIN, "shadow"])
def test_tips_and_jacobians_equal_pinocchio(name: str, tmp_path: Path) -> None:
    hand = _hand(name, tmp_path)
    tips, reference = TipKinematics(hand), hand.frame_kinematics()
    joints, frames = tips.tree
    n = len(joints.parent)
    o_rot, o_pos, jac = np.empty((n, 3, 3)), np.empty((n, 3)), np.empty((6, hand.nq))
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = rng.uniform(hand.lower, hand.upper)
        pos, rot = tips.poses(q)
        ref_pos, ref_rot = reference.poses(q)
        np.testing.assert_allclose(pos, ref_pos, rtol=0, atol=TOL)
        np.testing.assert_allclose(rot, ref_rot, rtol=0, atol=TOL)
        root_pos, _ = reference.root_poses(q, reference.tip_ids)
        ref_jac = reference.root_jacobians(reference.tip_ids)  # (F, 6, nq), canonical columns
        tips.poses(q)  # the joint frames of q in the kernel's buffers
        o_rot[:], o_pos[:] = tips._o_rot, tips._o_pos
        for f in range(len(hand.fingers)):
            tip_jacobian(joints.parent, joints.axis, joints.source, joints.mult, frames.joint, o_rot, o_pos, f,
                         root_pos[f], jac)  # fmt: skip
            np.testing.assert_allclose(jac, ref_jac[f], rtol=0, atol=TOL)
    if hand.config.coupled:  # the coupled joints were in the comparison: they share their drivers' coordinates
        assert len(set(joints.source[1:])) < n - 1


def test_blend_is_pinocchios_geodesic_also_near_half_a_turn() -> None:
    rng = np.random.default_rng(3)
    cases = []
    for _ in range(200):
        a = pin.exp3(rng.normal(size=3))
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.choice([rng.uniform(0, np.pi), np.pi - 10 ** rng.uniform(-9, -3), 1e-10])
        cases.append((a, a @ pin.exp3(angle * axis), rng.uniform(0, 1)))
    for a, b, t in cases:
        expected = a @ pin.exp3(t * pin.log3(a.T @ b))
        got = blend(a, b, t)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.T @ got, np.eye(3), rtol=0, atol=1e-12)
    a = pin.exp3(np.array([0.3, -0.2, 0.1]))
    np.testing.assert_allclose(blend(a, a, 0.5), a, atol=1e-15)


@pytest.mark.parametrize(
    ("hand", "mode"), [("allegro", "distance"), ("dlr_hit2", "workspace"), ("ubhand4", "cartesian")]
)
def test_reported_residuals_are_those_of_the_returned_command(hand: str, mode: str) -> None:
    """Through the whole compiled path (tips, IK inputs, IK), with no velocity limit: each active finger's
    |target − tip at the command| is the residual the IK reports, so the command is the point it evaluated."""
    ph, th = load_hand("paradigmatic"), load_hand(hand)
    mapper = Mapper(ph, th, resolve_parameters(th.config.mapping, {"mode": mode}))
    session = MappingSession(mapper)
    opposed = tuple(th.config.finger(f).source for f in th.fingers if f != "thumb")
    motion = tip_to_tip(ph, tuple(f for f in ("index", "middle", "ring", "little") if f in opposed))
    checked = 0
    for t in np.linspace(0, motion.duration, 1200):
        r = session.step(motion(float(t)))
        assert np.all(np.isfinite(r.q)) and np.all(r.q >= th.lower) and np.all(r.q <= th.upper)
        active = r.k > 0
        if active.any():
            pos, _ = mapper.th_tips.poses(r.q)
            gap = np.linalg.norm(pos - r.target_position, axis=1)
            np.testing.assert_allclose(gap[active], r.position_residual[active], rtol=0, atol=1e-9)
            checked += 1
    assert checked > 100
