"""The workspace build's in-process reuse: fingertip samples and the primary hand's side of each pair are computed
once per process (the evaluation's sweep of s, the same PH pair for every target hand), and reusing them gives
exactly what a build from nothing gives."""

from __future__ import annotations

import numpy as np
import pytest

from shared.algorithms.mapping import resolve_parameters
from shared.algorithms.mapping import workspace_build as wb
from shared.models.hands import load_hand


def _params(hand, **over):
    return resolve_parameters(hand.config.mapping, {"mode": "workspace", **over})


@pytest.fixture(scope="module")
def hands():
    return load_hand("paradigmatic"), load_hand("three_finger"), load_hand("allegro")


def test_samples_are_taken_once_and_cannot_be_changed(hands) -> None:
    ph = hands[0]
    first = wb.finger_samples(ph, "index", 5)
    assert wb.finger_samples(load_hand("paradigmatic"), "index", 5) is first  # by the model, not the object
    assert not first.flags.writeable
    assert wb.finger_samples(ph, "index", 6) is not first


def test_reused_parts_give_the_build_from_nothing(hands) -> None:
    ph, three, allegro = hands
    wb.build_workspaces(ph, three, _params(three, s=1.7))  # the PH's samples and its index, middle pairs
    reused = wb.build_workspaces(ph, allegro, _params(allegro, s=1.7))  # reuses them
    wb._SAMPLES.clear()
    wb._PRIMARY_PAIRS.clear()
    fresh = wb.build_workspaces(ph, allegro, _params(allegro, s=1.7))
    for a, b in zip(reused.pairs, fresh.pairs, strict=True):
        assert a.grid is not b.grid
        assert np.array_equal(a.grid, b.grid) and np.array_equal(a.grid_origin, b.grid_origin)
        assert np.array_equal(a.ph_hull.equations, b.ph_hull.equations) and a.ph_voxels == b.ph_voxels
        assert np.array_equal(a.th_centroid, b.th_centroid) and a.b == b.b and a.th_voxels == b.th_voxels
        assert not a.grid.flags.writeable and not a.ph_hull.equations.flags.writeable


def test_target_hands_share_the_primary_pair_only_for_the_same_parameters(hands) -> None:
    ph, three, allegro = hands
    a = {p.source: p for p in wb.build_workspaces(ph, three, _params(three, s=1.7)).pairs}
    b = {p.source: p for p in wb.build_workspaces(ph, allegro, _params(allegro, s=1.7)).pairs}
    c = {p.source: p for p in wb.build_workspaces(ph, allegro, _params(allegro, s=2.5)).pairs}
    assert a["index"].grid is b["index"].grid  # the PH's thumb–index pair, built once
    assert not np.array_equal(b["index"].grid, c["index"].grid)
    assert np.array_equal(b["index"].ph_hull.equations, c["index"].ph_hull.equations)  # H does not depend on s
