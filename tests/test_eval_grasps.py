"""The evaluation's grasps (issue 22): the sphere on the joint mapping alone, the cylinder pinched by the hybrids,
and `grasped` / the grasp metrics consistent with the simulator's contacts.

Single experiments through `run_named` (no suite, no report): each run is a few seconds of lock-step.
"""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from shared.evaluation.metrics import grasp_metric
from shared.evaluation.runner import HYBRIDS, Trace, run_named
from shared.evaluation.suite import HANDS
from shared.hands import load_hand
from shared.metrics.quality import Quality

pytestmark = pytest.mark.slow


@cache
def _trace(hand: str, mapping: str, experiment: str) -> Trace:
    return run_named(hand, mapping, experiment)


def _entry(trace: Trace) -> dict:
    return grasp_metric(trace, Quality(load_hand("paradigmatic"), load_hand(trace.hand)))


@pytest.mark.parametrize("hand", HANDS)
def test_sphere_hybrids_coincide_with_the_joint_mapping(hand: str) -> None:
    """The sphere enforces the joint mapping (the paper's protocol): distance and workspace command exactly what
    joint commands, so their figures are the joint baseline's; and the joint mapping grasps, every finger on it."""
    joint = _trace(hand, "joint", "sphere")
    baseline = _entry(joint)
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


# Not yet (issue 22 open on these). The pinch stops thumb and index together once both touch (shared/nodes/grasp.py).
# What is left is geometric, traced on the mapper-only pinch (the command a run follows up to its first hold): on
# these three runs the index's links pass through the rod's centre (the tips' meeting point at the PH contact)
# while its gain is still below 0.99 — a rod of zero radius through that point, at any axis perpendicular to the
# thumb–index line (12 tried) or along the hand's x, is crossed by the index before k = 0.99 (clearance −1.7 mm
# at best on dlr_hit2 distance, −9 mm on dlr_hit2 workspace, −2.5 mm on allegro workspace). Under eq. 6 the index
# is (1 − k) of the way from its Cartesian target at gain k, and on these hands its joint-phase path or transition
# crosses the meeting point itself; so no placement there closes the rod in the Cartesian phase alone.
# allegro distance: the index touches at k = 1 but the PH is held before the tips meet, and the held pose's tips
# close ~6-8 mm beside the rod's axis (the meeting point drifts along the pinch as the PH closes), so the index
# loses the rod.
CYLINDER_NOT_YET = {
    ("allegro", "distance"): "the index touches at k = 1, then loses the rod: the held pose's tips close beside it",
    ("allegro", "workspace"): "the index's links cross the meeting point during the transition (first touch k = 0.71)",
    ("dlr_hit2", "distance"): "the index's joint-phase path crosses the meeting point (first touch k = 0.09)",
    ("dlr_hit2", "workspace"): "the index's joint-phase path and transition cross the meeting point (k = 0)",
}


@pytest.mark.parametrize(
    ("hand", "mapping"),
    [
        pytest.param(h, m, marks=pytest.mark.xfail(strict=True, reason=CYLINDER_NOT_YET[(h, m)]))
        if (h, m) in CYLINDER_NOT_YET
        else (h, m)
        for h in HANDS
        for m in HYBRIDS
    ],
)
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
