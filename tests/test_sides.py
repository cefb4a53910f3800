"""Left hands, in process: the left PH is the right one mirrored (its forward kinematics, its URDF in step with the
generator), and a left pair maps as its right twins do: left PH -> Shadow left gives the joint commands of right
PH -> Shadow right for the same PH joints; the right PH's frames mapped onto a left target (`--mirror`) too."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.core.errors import ParameterError
from shared.models.hands import HandKinematics, builtin_hands_dir, load_hand, load_hand_config
from shared.models.hands.propose import propose, write_folder
from shared.models.hands.registry import primary_for_side
from shared.models.human.motions import tip_to_tip

SHADOW = Path(__file__).parent / "data" / "hands" / "shadow_hand"
MIRROR = np.array([-1.0, 1.0, 1.0])  # x -> -x, hand frame
FRAMES = 600  # tip-to-tip frames mapped: every finger's approach, contact and release
# Without the collision step the two pairs differ by the IK's convergence alone (the Shadow hand's two URDFs are
# mirrors to 1e-12 m): measured 7e-6 rad, so 1e-4. The collision step reads the URDFs' collision shapes, which
# dex-urdf did not mirror exactly (palm shapes placed up to 4 mm apart in z, the right hand's meshes on the left),
# so the two collision models are not mirror images, nor are the pairs left out for touching at the zero pose
# (ffknuckle–mfknuckle, 0.2 mm, on the right only): with the collision step converged on the pinch's metric, the
# twins measured up to 0.049 rad apart on two frames of 600 (2.5e-3 before), so 0.1 (a side's sign
# or offset wrong is a radian off).
IK_TOLERANCE = 1e-4  # [rad]
COLLISION_TOLERANCE = 1e-1  # [rad]


@pytest.fixture(scope="module")
def shadows(tmp_path_factory: pytest.TempPathFactory) -> dict[str, HandKinematics]:
    out = tmp_path_factory.mktemp("shadows")
    return {
        side: HandKinematics(load_hand_config(write_folder(propose(SHADOW / f"shadow_hand_{side}.urdf"), out / side)))
        for side in ("right", "left")
    }


def test_left_ph_is_the_right_one_mirrored() -> None:
    right, left = load_hand("paradigmatic"), load_hand("paradigmatic_left")
    assert (right.config.side, left.config.side) == ("right", "left")
    assert left.joint_names == right.joint_names
    np.testing.assert_array_equal(left.lower, right.lower)
    np.testing.assert_array_equal(left.upper, right.upper)
    rng = np.random.default_rng(33)
    for q in [right.neutral(), right.mid_range(), *rng.uniform(right.lower, right.upper, (25, right.nq))]:
        r, m = right.forward(q), left.forward(q)
        np.testing.assert_allclose(m.tip_position, r.tip_position * MIRROR, atol=1e-12)  # across the y-z plane
        np.testing.assert_allclose(m.base_position, r.base_position * MIRROR, atol=1e-12)
        np.testing.assert_allclose(left.tip_jacobians(q)[:, :3], right.tip_jacobians(q)[:, :3] * MIRROR[:, None])
        # Tip frames keep the convention (x outward, z towards the pad): the mirror image with y turned.
        mirrored = MIRROR[:, None] * r.tip_rotation * np.array([1.0, -1.0, 1.0])
        np.testing.assert_allclose(m.tip_rotation, mirrored, atol=1e-8)  # (URDF angles to 9 digits)


def test_left_ph_urdf_is_the_generators() -> None:
    script = Path(__file__).parents[1] / "tools" / "make_hand_urdfs.py"
    spec = importlib.util.spec_from_file_location("make_hand_urdfs", script)
    assert spec is not None and spec.loader is not None
    generator = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = generator  # (its dataclasses look their module up)
    try:
        spec.loader.exec_module(generator)
    finally:
        del sys.modules[spec.name]
    hands = builtin_hands_dir()
    for name, right in generator.MIRRORED.items():
        made = generator.mirrored_urdf((hands / right / "hand.urdf").read_text(), name, right)
        assert made == (hands / name / "hand.urdf").read_text(), f"rerun tools/make_hand_urdfs.py ({name})"


def _commands(primary: HandKinematics, target: HandKinematics, overrides: dict) -> np.ndarray:
    session = MappingSession(Mapper(primary, target, resolve_parameters(target.config.mapping, overrides)))
    motion = tip_to_tip(load_hand("paradigmatic"), ("index", "middle", "ring", "little"))
    return np.array([session.step(motion(float(t)), None).q for t in np.linspace(0.0, motion.duration, FRAMES)])


@pytest.mark.parametrize(
    ("overrides", "tolerance"),
    [
        ({"mode": "joint", "collision_avoidance": False}, IK_TOLERANCE),
        ({"mode": "distance", "collision_avoidance": False}, IK_TOLERANCE),
        ({"mode": "workspace", "collision_avoidance": False}, IK_TOLERANCE),
        ({}, COLLISION_TOLERANCE),  # the hand's defaults: workspace, the collision step on
    ],
    ids=["joint", "distance", "workspace", "defaults"],
)
def test_left_pair_maps_as_its_right_twins(
    shadows: dict[str, HandKinematics], overrides: dict, tolerance: float
) -> None:
    right = _commands(load_hand("paradigmatic"), shadows["right"], overrides)
    left = _commands(load_hand("paradigmatic_left"), shadows["left"], overrides)
    np.testing.assert_allclose(left, right, atol=tolerance, rtol=0)
    assert np.ptp(right, axis=0).max() > 1.0  # (the motion moves the hand: the comparison means something)


def test_right_ph_frames_onto_a_left_target_map_from_the_left_twin(shadows: dict[str, HandKinematics]) -> None:
    """The graph has one PH, the right: a left target given `--mirror` is mapped from the PH's mirror twin."""
    overrides = {"mode": "workspace", "collision_avoidance": False}
    mapper = Mapper(load_hand("paradigmatic"), shadows["left"], resolve_parameters({}, overrides))
    assert mapper.mirrored and mapper.primary.name == "paradigmatic"  # (the frames it checks are the right PH's)
    mirrored = _commands(load_hand("paradigmatic"), shadows["left"], overrides)
    same_side = _commands(load_hand("paradigmatic_left"), shadows["left"], overrides)
    np.testing.assert_allclose(mirrored, same_side, atol=1e-12, rtol=0)


def test_a_primary_without_a_twin_is_refused(tmp_path: Path) -> None:
    import shutil

    folder = tmp_path / "my_ph"
    shutil.copytree(builtin_hands_dir() / "paradigmatic", folder)
    toml = folder / "hand.toml"
    toml.write_text(toml.read_text().replace('name = "paradigmatic"', 'name = "my_ph"'))
    with pytest.raises(ParameterError, match=r"'my_ph' is a right hand and has no mirror twin for a left target"):
        primary_for_side(HandKinematics(load_hand_config(folder)), "left")
