"""The simulator on a URDF as users download them: links without inertials and fingertips without collision
geometry get small inertials and tip spheres in simulation (a patched copy; the user's file untouched), with one
warning each, and the hand then follows its commands and reports its fingertips touching."""

from __future__ import annotations

import logging
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.simulation import SimulatedHand
from shared.algorithms.simulation.urdf_patch import TIP_SPHERE_RADIUS
from shared.models.hands import load_hand

ROOT = Path(__file__).resolve().parents[1]
STRIPPED = ("palm", "index_link4", "thumb_tip", "index_tip", "middle_tip", "ring_tip")  # no <inertial>
NO_COLLISION = ("thumb_tip", "index_tip", "middle_tip", "ring_tip")


@pytest.fixture
def bare_hand(tmp_path: Path) -> Path:
    """allegro as a careless URDF: some links without <inertial>, the fingertip links without <collision>."""
    folder = tmp_path / "bare_allegro"
    shutil.copytree(ROOT / "hands" / "allegro", folder)
    toml = folder / "hand.toml"
    toml.write_text(toml.read_text().replace('name = "allegro"', 'name = "bare_allegro"', 1))
    urdf = folder / "hand.urdf"
    text = urdf.read_text()
    for link in STRIPPED:
        text, n = re.subn(rf'(<link name="{link}">.*?)<inertial>.*?</inertial>', r"\1", text, count=1, flags=re.S)
        assert n == 1, link
    for link in NO_COLLISION:
        text, n = re.subn(rf'(<link name="{link}">.*?)<collision>.*?</collision>', r"\1", text, count=1, flags=re.S)
        assert n == 1, link
    urdf.write_text(text)
    return folder


def test_missing_inertials_and_tip_shapes_are_supplied_with_one_warning_each(bare_hand: Path, caplog) -> None:
    urdf = bare_hand / "hand.urdf"
    before = urdf.read_bytes()
    hand = load_hand(bare_hand)
    with caplog.at_level(logging.WARNING, logger="handmap.simulation"), SimulatedHand(hand) as sim:
        warnings = [r.getMessage() for r in caplog.records if r.name == "handmap.simulation"]
        assert len(warnings) == 2, warnings
        inertial, tips = warnings
        assert "<inertial>" in inertial and all(link in inertial for link in STRIPPED)
        assert "collision" in tips and all(link in tips for link in NO_COLLISION)
        assert set(sim.patch.inertials) == set(STRIPPED)
        assert set(sim.patch.tip_spheres) == set(NO_COLLISION)
        for mass, _ in sim.patch.supplied.values():
            assert 0.001 <= mass <= 0.2  # grams, not PyBullet's 1 kg

        # A commanded pose is reached: the motors move the light links (PyBullet's 1 kg, 1 kg m² would not).
        target = hand.lower + 0.6 * (hand.upper - hand.lower)
        sim.command(target)
        sim.step(2000)
        assert np.abs(sim.joint_positions() - target).max() < 0.02
    assert urdf.read_bytes() == before  # the user's file is never written


def test_tip_spheres_touch_where_the_tips_meet(bare_hand: Path) -> None:
    hand = load_hand(bare_hand)
    with SimulatedHand(hand) as sim:
        assert sim.touching_fingers() == []
        # Find, by the kinematics, a pose where the thumb and index tips come within the spheres' reach.
        from shared.algorithms.mapping.reach import closest_approach

        best = closest_approach(hand, "index")
        sim.reset(best.q)
        sim.step(1)
        pos, _ = sim.tip_poses()
        i, t = hand.fingers.index("index"), hand.fingers.index("thumb")
        assert np.linalg.norm(pos[i] - pos[t]) < 2 * TIP_SPHERE_RADIUS
        assert ("thumb", "index") in sim.touching_fingers()


def test_built_in_hands_load_unpatched() -> None:
    for name in ("allegro", "dlr_hit2", "ubhand4", "three_finger", "paradigmatic"):
        with SimulatedHand(load_hand(name)) as sim:
            assert not sim.patch, (name, sim.patch)
