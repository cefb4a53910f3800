"""The digit chains as kinematic trees (`digit_tree`): the compiled kernels on them give the chains' points and
Jacobians (`tests/reference/chains.py`, which `test_human_fit` holds to Pinocchio) to round-off, and a new
geometry written in place moves them as new trees would."""

from __future__ import annotations

import numpy as np
import pytest

from shared.models.hands import load_hand
from shared.models.hands.tree_kernel import tip_jacobian, tip_poses
from shared.models.human.chains import ChainGeometry, ph_geometry
from shared.models.human.digit_tree import digit_trees, set_geometry
from tests.reference.chains import chain_points_and_jacobian


@pytest.fixture(scope="module")
def ph():
    return load_hand("paradigmatic")


def points_and_jacobian(trees, q):
    """(n, 3, 3) chain points [m] and their position Jacobians (n, 3, 3, 4) [m/rad] over each chain's joints
    from `tree_kernel`, q (n, 4) [rad]."""
    n = len(trees.joints.parent)
    pos, jac = np.empty((n, 3, 3)), np.empty((n, 3, 3, 4))
    o_rot, o_pos, rot, full = np.empty((5, 3, 3)), np.empty((5, 3)), np.empty((3, 3, 3)), np.empty((6, 4))
    for i in range(n):
        joints = [a[i] for a in trees.joints]
        tips = [a[i] for a in trees.tips]
        tip_poses(*joints, *tips, np.ascontiguousarray(q[i]), o_rot, o_pos, rot, pos[i])
        parent, _, _, axis, source, mult, _ = joints
        for k in range(3):
            tip_jacobian(parent, axis, source, mult, tips[0], o_rot, o_pos, k, pos[i, k], full)
            jac[i, k] = full[:3]
    return pos, jac


def person_geometry(rng, ph):
    base = ph_geometry(ph)
    return ChainGeometry(base.bases + rng.normal(0, 0.005, (5, 3)), base.lengths * rng.uniform(0.8, 1.25, (5, 3)))


def test_tree_points_and_jacobians_are_the_chains(ph):
    rng = np.random.default_rng(30)
    geometry = person_geometry(rng, ph)
    trees = digit_trees(geometry)
    for _ in range(200):
        q = rng.uniform(ph.lower - 0.3, ph.upper + 0.3)
        pos, jac = points_and_jacobian(trees, q.reshape(5, 4))
        ref_points, ref_jac = chain_points_and_jacobian(q, geometry)
        np.testing.assert_allclose(pos, ref_points, rtol=0, atol=1e-15)
        np.testing.assert_allclose(jac, ref_jac, rtol=0, atol=1e-15)


def test_stacked_chains_are_thumbs_every_fifth(ph):
    """Ten chains (the fit's: the person's, then the PH's) are two hands, each with its thumb first."""
    rng = np.random.default_rng(32)
    person, own = person_geometry(rng, ph), ph_geometry(ph)
    trees = digit_trees(ChainGeometry(np.vstack([person.bases, own.bases]), np.vstack([person.lengths, own.lengths])))
    q = rng.uniform(ph.lower, ph.upper)
    pos = points_and_jacobian(trees, np.vstack([q.reshape(5, 4)] * 2))[0]
    np.testing.assert_allclose(pos[:5], chain_points_and_jacobian(q, person)[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(pos[5:], chain_points_and_jacobian(q, own)[0], rtol=0, atol=1e-15)
    with pytest.raises(ValueError):
        digit_trees(ChainGeometry(own.bases[:4], own.lengths[:4]))


def test_set_geometry_in_place_equals_new_trees(ph):
    rng = np.random.default_rng(31)
    first = person_geometry(rng, ph)
    trees = digit_trees(first)
    arrays = [*trees.joints, *trees.tips]
    other = person_geometry(rng, ph)
    q = rng.uniform(ph.lower, ph.upper).reshape(5, 4)
    before = points_and_jacobian(trees, q)[0]
    set_geometry(trees, other)
    assert all(a is b for a, b in zip(arrays, (*trees.joints, *trees.tips)))  # the kernels' arrays kept
    after, fresh = points_and_jacobian(trees, q)[0], points_and_jacobian(digit_trees(other), q)[0]
    np.testing.assert_array_equal(after, fresh)
    assert np.abs(after - before).max() > 1e-3  # the new geometry moved the points
    # Chains from `first` on: the others keep theirs.
    set_geometry(trees, ChainGeometry(first.bases[3:], first.lengths[3:]), first=3)
    mixed = points_and_jacobian(trees, q)[0]
    np.testing.assert_array_equal(mixed[:3], fresh[:3])
    np.testing.assert_array_equal(mixed[3:], before[3:])
