"""The thin cylinder's PH motion (`motions.rod_pinch`): its contact pose, its closing order, and that the glove
emulator's scenario and the evaluation play the same motion while the tip-to-tip motions keep theirs."""

from __future__ import annotations

import numpy as np
import pytest

from shared.models.hands import load_hand
from shared.models.human import motions
from shared.models.human.motions import APPROACH, HOLD, make_motion, open_pose, rod_pinch, rod_pinch_pose


@pytest.fixture(scope="module")
def ph():
    return load_hand("paradigmatic")


def test_the_rod_pinch_pose_meets_the_tips_with_the_index_hooked(ph) -> None:
    """Thumb and index tips meet (< 0.01 mm), the index's MCP at its lower limit and PIP, DIP at their upper
    ones; every other finger stays at the open pose."""
    q = np.array(rod_pinch_pose(ph.name))
    tips = ph.tip_positions(q)
    assert np.linalg.norm(tips[ph.fingers.index("thumb")] - tips[ph.fingers.index("index")]) < 1e-5
    j = {n: i for i, n in enumerate(ph.joint_names)}
    assert q[j["index_mcp"]] == ph.lower[j["index_mcp"]]
    assert q[j["index_pip"]] == ph.upper[j["index_pip"]] and q[j["index_dip"]] == ph.upper[j["index_dip"]]
    assert np.all(q >= ph.lower) and np.all(q <= ph.upper)
    others = np.concatenate([ph.finger_joint_index[f] for f in ("middle", "ring", "little")])
    assert np.array_equal(q[others], open_pose(ph)[others])


def test_the_index_closes_from_its_tip_and_the_pinch_is_held(ph) -> None:
    """Open at 0, the contact pose from the end of the approach through the hold, open again at the end; on the
    way in the DIP leads the PIP, which leads the MCP (fractions of each joint's travel)."""
    motion, q_open, q_contact = rod_pinch(ph), open_pose(ph), np.array(rod_pinch_pose(ph.name))
    assert np.array_equal(motion(0.0), q_open)
    assert np.allclose(motion(APPROACH), q_contact) and np.array_equal(motion(APPROACH + HOLD / 2), q_contact)
    assert np.allclose(motion(motion.duration), q_open)
    j = {n: i for i, n in enumerate(ph.joint_names)}
    for x in (0.3, 0.5, 0.7):
        q = motion(x * APPROACH)
        done = {n: (q[j[n]] - q_open[j[n]]) / (q_contact[j[n]] - q_open[j[n]]) for n in motions.ROD_PINCH_WINDOWS}
        assert done["index_dip"] > done["index_pip"] > done["index_mcp"], (x, done)
    for t in np.linspace(0.0, motion.duration, 41):
        q = motion(t)
        assert np.all(q >= ph.lower - 1e-12) and np.all(q <= ph.upper + 1e-12)


def test_the_cylinder_scenario_plays_the_rod_pinch_and_tip_to_tip_keeps_its_contacts(ph) -> None:
    """`make_motion("cylinder")` (the glove emulator's scenario) is the evaluation's rod pinch; the tip-to-tip
    motion still meets each finger at `contact_pose` (unchanged by the rod pinch)."""
    cylinder, reference = make_motion("cylinder", ph), rod_pinch(ph)
    assert cylinder.name == "cylinder" and cylinder.duration == reference.duration
    for t in np.linspace(0.0, reference.duration, 17):
        assert np.array_equal(cylinder(t), reference(t))
    tip_to_tip = make_motion("tip_to_tip", ph)
    assert np.allclose(tip_to_tip(APPROACH), motions.contact_pose(ph.name, "index"))
    assert not np.allclose(motions.contact_pose(ph.name, "index"), rod_pinch_pose(ph.name))


def test_the_rod_pinch_pose_is_cached_under_its_own_key(ph, tmp_path, monkeypatch) -> None:
    """Solved once and stored beside the contact poses under a distinct name; read back bit for bit."""
    monkeypatch.setenv("HANDMAP_CACHE_DIR", str(tmp_path))
    solved = rod_pinch_pose.__wrapped__(ph.name)
    files = list((tmp_path / "motions").glob(f"{ph.name}--rod_pinch--*.json"))
    assert len(files) == 1
    assert rod_pinch_pose.__wrapped__(ph.name) == solved == rod_pinch_pose(ph.name)
