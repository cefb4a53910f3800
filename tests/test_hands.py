"""Every hand folder: the folder contract, Pinocchio against the DH reference and against PyBullet, and a
simulated second under random targets. Parametrized over hands/: a new hand needs no test code."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.simulation import SimulatedHand, SimulationSettings
from shared.apps.hand_contract import PASS, check_folder
from shared.models.hands import HandKinematics, load_hand, load_hand_config
from tests.dh_reference import reference, reference_map, rigid_fit, tip_mm


def kinematics(folder: Path) -> HandKinematics:
    return HandKinematics(load_hand_config(folder))


def test_folder_contract(hand_folder: Path) -> None:
    """`hands check` on every built-in folder (its mapping items are in test_hands_check.py): every item PASS."""
    assert (hand_folder / "README.md").is_file(), f"{hand_folder.name}: README.md missing"
    report = check_folder(hand_folder, mapping=False)
    # The curated joint maps of dlr_hit2, ubhand4 and three_finger turn some abduction and thumb entries against
    # their primary joint's tip motion; check reports that as WARN, which these folders carry for now.
    # allegro's, three_finger's and ubhand4's collision shapes overlap at the zero pose (a thumb base in the palm
    # box, finger bases in each other): the model and the simulator leave those pairs out, and check warns of them.
    bad = [
        i
        for i in report.items
        if i.status != PASS
        and i.name != "joint_map"
        and not (
            i.name == "collision_model" and i.data and i.data["excluded_at_zero_pose"] and not i.data["unread_meshes"]
        )
    ]
    assert not bad, bad
    assert all(i.status != "FAIL" for i in report.items)
    hand = kinematics(hand_folder)
    assert hand.nq == len(hand.full_joint_names) - len(hand.config.coupled)


def test_loads_in_pinocchio_and_pybullet(hand_folder: Path) -> None:
    hand = kinematics(hand_folder)
    assert hand.model.nq == hand.nq
    poses = hand.forward(hand.neutral())
    assert poses.tip_position.shape == (len(hand.fingers), 3)
    with SimulatedHand(hand) as sim:
        assert len(sim.joint_ids) == len(hand.full_joint_names)


def _reference_tips(hand: HandKinematics, entry: dict, ref: dict, q: np.ndarray) -> np.ndarray:
    full = dict(zip(hand.full_joint_names, hand.full_positions(q)))
    rows = []
    for finger in hand.config.fingers:
        src = ref["fingers"][entry["fingers"][finger.name]]
        rows.append(tip_mm(src, np.array([full[j] for j in finger.joints])) / 1000.0)
    return np.array(rows)


def test_fingertips_match_dh_reference(hand_folder: Path) -> None:
    """Zero pose and random poses within limits, to 0.1 mm, up to one rigid placement of the hand frame."""
    entry = reference_map().get(hand_folder.name)
    if entry is None:
        pytest.skip(f"{hand_folder.name} has no DH reference")
    hand = kinematics(hand_folder)
    ref = reference()[entry["source"]]
    rng = np.random.default_rng(7)
    poses = [np.zeros(hand.nq)] + [rng.uniform(hand.lower, hand.upper) for _ in range(25)]
    ours = np.vstack([hand.tip_positions(q) for q in poses])
    theirs = np.vstack([_reference_tips(hand, entry, ref, q) for q in poses])
    r, t = rigid_fit(theirs, ours)
    assert np.linalg.det(r) == pytest.approx(1.0)
    residual = np.abs(theirs @ r.T + t - ours).max()
    assert residual < 1e-4, f"{hand.name}: fingertips differ from the DH reference by {residual * 1000:.4f} mm"


def test_pinocchio_and_pybullet_agree(hand_folder: Path) -> None:
    hand = kinematics(hand_folder)
    rng = np.random.default_rng(11)
    with SimulatedHand(hand) as sim:
        for _ in range(20):
            q = rng.uniform(hand.lower, hand.upper)
            sim.reset(q)
            pos, _ = sim.tip_poses()
            np.testing.assert_allclose(pos, hand.tip_positions(q), atol=1e-6)
            np.testing.assert_allclose(sim.joint_positions(), q, atol=1e-12)


def test_one_simulated_second_under_random_targets(hand_folder: Path) -> None:
    hand = kinematics(hand_folder)
    rng = np.random.default_rng(3)
    # Random targets put fingers through each other, which no command does (the collision step): with
    # self-collision on, a thumb driven into the index pushes its abduction past its limit. The limits are tested
    # alone; self-collision is test_sim_self_collision.py's.
    with SimulatedHand(hand, SimulationSettings(self_collision=False)) as sim:
        dt = sim.settings.timestep
        velocity = np.array([hand.urdf.joint(n).velocity for n in hand.full_joint_names])
        # PyBullet's limits are constraints: a joint may cross by what it travels in one step at full speed.
        tolerance = velocity * dt * 1.5
        worst = 0.0
        for _ in range(10):
            sim.command(rng.uniform(hand.lower, hand.upper))
            for _ in range(int(0.1 / dt)):
                sim.step()
                full = sim.full_joint_positions()
                assert np.all(np.isfinite(full))
                over = np.maximum(hand.full_lower - full, full - hand.full_upper) - tolerance
                worst = max(worst, float(over.max()))
        assert worst <= 0.0, f"{hand.name}: a joint left its limits by {worst:.4f} rad beyond the tolerance"


def test_jacobians_match_finite_differences(hand_folder: Path) -> None:
    hand = kinematics(hand_folder)
    q = hand.mid_range()
    jac = hand.tip_jacobians(q)
    eps = 1e-6
    for i in range(hand.nq):
        dq = np.zeros(hand.nq)
        dq[i] = eps
        numeric = (hand.tip_positions(q + dq) - hand.tip_positions(q - dq)) / (2 * eps)
        np.testing.assert_allclose(jac[:, :3, i], numeric, atol=1e-6)


def test_hand_frame_axes_mean_the_same(hand_folder: Path) -> None:
    """Flexing every finger's last joint moves its tip out of the palm (+z); the index lies on the +x side of
    the other fingers (x runs from the little finger to the index), on the -x side on a left hand (its frame is
    the right one's mirrored)."""
    hand = kinematics(hand_folder)
    q0 = hand.neutral()
    before = hand.tip_positions(q0)
    q1 = q0.copy()
    for finger in hand.fingers:
        last = hand.finger_joint_index[finger][-1]
        q1[last] = min(hand.upper[last], q0[last] + 0.3)
    moved = hand.tip_positions(q1) - before
    for finger, dz in zip(hand.fingers, moved[:, 2]):
        if finger != "thumb":
            assert dz > 0, f"{hand.name}/{finger}: flexion moves the tip into the palm side z<0"
    names = list(hand.fingers)
    if "index" in names and "middle" in names:
        towards_index = -1.0 if hand.config.side == "left" else 1.0
        assert towards_index * (before[names.index("index"), 0] - before[names.index("middle"), 0]) > 0


def test_load_by_name_equals_load_by_path(hand_folder: Path) -> None:
    by_name, by_path = load_hand(hand_folder.name), load_hand(str(hand_folder))
    assert by_name.joint_names == by_path.joint_names
