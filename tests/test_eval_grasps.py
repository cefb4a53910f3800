"""The evaluation's grasps (issue 22): the sphere on the joint mapping alone, the cylinder pinched by the hybrids,
and `grasped` / the grasp metrics consistent with the simulator's contacts.

Single experiments through `run_named` (no suite, no report): each run is a few seconds of lock-step.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from shared.algorithms.figures.quality import Quality
from shared.apps.evaluation.metrics import grasp_metric
from shared.apps.evaluation.runner import HYBRIDS, Trace, run_named
from shared.apps.evaluation.suite import HANDS
from shared.models.hands import load_hand

pytestmark = pytest.mark.slow


@cache
def _trace(hand: str, mapping: str, experiment: str) -> Trace:
    return run_named(hand, mapping, experiment)


def _entry(trace: Trace) -> dict:
    return grasp_metric(trace, Quality(load_hand("paradigmatic"), load_hand(trace.hand)))


# dlr_hit2's joint-mapped thumb sweeps across the palm into its index and ring on the way to the sphere: with the
# simulator's self-collision on, the thumb holds the index and middle off the sphere (thumb_link2 against index_link4
# and index_tip in most states), and the collision step, keeping the commands clear of that, the ring too. A finding
# about that hand's joint map, which a simulator letting fingers pass through each other hid; the hybrids still
# coincide with the joint mapping there.
THUMB_IN_THE_WAY = {"dlr_hit2"}


@pytest.mark.parametrize("hand", HANDS)
def test_sphere_hybrids_coincide_with_the_joint_mapping(hand: str) -> None:
    """The sphere enforces the joint mapping (the paper's protocol): distance and workspace command exactly what
    joint commands, so their figures are the joint baseline's; and the joint mapping grasps, every finger on it
    (but where the thumb is in the fingers' way)."""
    joint = _trace(hand, "joint", "sphere")
    baseline = _entry(joint)
    if hand in THUMB_IN_THE_WAY:
        assert not joint.grasped and {"thumb", "little"} <= set(joint.final_contacts), joint.final_contacts
        assert baseline["value"] is None  # (the metric is "at the grasp": none here)
    else:
        assert joint.grasped and set(joint.final_contacts) == set(joint.fingers), joint.final_contacts
        assert baseline["value"] is not None and baseline["value_sim"] is not None
    for mapping in HYBRIDS:
        trace = _trace(hand, mapping, "sphere")
        assert trace.mapping == mapping and trace.enforced == "joint"
        assert np.array_equal(trace.q_command, joint.q_command)
        assert np.array_equal(trace.q_sim, joint.q_sim)
        assert not trace.k.any()
        entry = _entry(trace)
        for key in ("value", "per_finger", "value_sim", "per_finger_sim", "grasped", "touching", "contact_time_s"):
            assert entry[key] == baseline[key], key


@pytest.mark.parametrize("hand", HANDS)
@pytest.mark.parametrize("mapping", HYBRIDS)
def test_every_hybrid_cylinder_run_grasps(hand: str, mapping: str) -> None:
    """Thumb and index touch the rod at the end of the pinch's hold, both PH fingers held there, the index having
    first touched in the Cartesian phase (k = 1: the pinch, not the joint map, closed on the rod)."""
    trace = _trace(hand, mapping, "cylinder")
    assert trace.grasped, f"touching at the grasp: {trace.final_contacts}"
    assert {"thumb", "index"} <= set(trace.held)
    assert trace.contact_gain["index"] >= 0.99, trace.contact_gain


@pytest.mark.parametrize(("hand", "mapping", "experiment"), [("three_finger", "joint", "cylinder")])
def test_grasped_follows_the_contacts_and_gates_the_metric(hand: str, mapping: str, experiment: str) -> None:
    """`grasped` is exactly "every finger the grasp needs touches at the last frame"; without a grasp the metric
    at the grasp is null, with the reason. (The joint map does not pinch: its tips never reach the rod.)"""
    for trace in (_trace(hand, mapping, experiment), _trace(hand, "joint", "sphere")):
        entry = _entry(trace)
        assert entry["grasped"] == all(f in entry["touching"] for f in entry["grasp_fingers"])
        assert entry["touching"] == list(trace.final_contacts)
        assert set(entry["held"]) <= set(entry["contact_time_s"])
        assert "thumb" in entry["grasp_fingers"]
        if entry["grasped"]:
            assert entry["value"] is not None and all(v is not None for v in entry["per_finger"].values())
        else:
            assert entry["value"] is None and entry["value_sim"] is None
            assert all(v is None for v in entry["per_finger"].values())
            assert entry["note"].startswith("no grasp")
    assert not _entry(_trace(hand, mapping, experiment))["grasped"]
