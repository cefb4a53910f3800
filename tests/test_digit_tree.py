"""The person's hand as a kinematic tree (`digit_tree`): the compiled kernels on it give the digit chains' points
and Jacobians (`fit_kernel`, `tests/reference/chains.py`) to round-off, and a new geometry written in place
moves them as a new tree would."""

from __future__ import annotations

import numpy as np
import pytest

from shared.algorithms.fitting.fit_kernel import digit_points
from shared.models.hands import load_hand
from shared.models.hands.tree_kernel import tip_jacobian, tip_poses
from shared.models.human.chains import ChainGeometry, ph_geometry
from shared.models.human.digit_tree import digit_tree, set_geometry
from tests.reference.chains import chain_points_and_jacobian


@pytest.fixture(scope="module")
def ph():
    return load_hand("paradigmatic")


def points_and_jacobian(tree, q):
    """(15, 3) tip-frame origins [m] and their position Jacobians (15, 3, 20) [m/rad] from `tree_kernel`."""
    n, f = len(tree.joints.parent), len(tree.tips.joint)
    o_rot, o_pos = np.empty((n, 3, 3)), np.empty((n, 3))
    rot, pos = np.empty((f, 3, 3)), np.empty((f, 3))
    tip_poses(*tree.joints, *tree.tips, q, o_rot, o_pos, rot, pos)
    jac = np.empty((f, 6, q.size))
    for i in range(f):
        j = tree.joints
        tip_jacobian(j.parent, j.axis, j.source, j.mult, tree.tips.joint, o_rot, o_pos, i, pos[i], jac[i])
    return pos, jac[:, :3]


def person_geometry(rng, ph):
    base = ph_geometry(ph)
    return ChainGeometry(base.bases + rng.normal(0, 0.005, (5, 3)), base.lengths * rng.uniform(0.8, 1.25, (5, 3)))


def test_tree_points_and_jacobians_are_the_chains(ph):
    rng = np.random.default_rng(30)
    geometry = person_geometry(rng, ph)
    tree = digit_tree(geometry)
    for _ in range(200):
        q = rng.uniform(ph.lower - 0.3, ph.upper + 0.3)
        pos, jac = points_and_jacobian(tree, q)
        for c in range(5):
            floats = digit_points(q[4 * c : 4 * c + 4].tolist(), geometry.bases[c], geometry.lengths[c], c == 0)
            np.testing.assert_allclose(pos[3 * c : 3 * c + 3], floats, rtol=0, atol=1e-15)
        ref_points, ref_jac = chain_points_and_jacobian(q, geometry)
        np.testing.assert_allclose(pos, ref_points.reshape(15, 3), rtol=0, atol=1e-15)
        for c in range(5):
            rows = jac[3 * c : 3 * c + 3]
            np.testing.assert_allclose(rows[:, :, 4 * c : 4 * c + 4], ref_jac[c], rtol=0, atol=1e-15)
            rows = np.delete(rows, np.s_[4 * c : 4 * c + 4], axis=2)
            assert not rows.any()  # a digit's points move with its own joints only


def test_set_geometry_in_place_equals_a_new_tree(ph):
    rng = np.random.default_rng(31)
    tree = digit_tree(person_geometry(rng, ph))
    arrays = [a for a in (*tree.joints, *tree.tips)]
    other = person_geometry(rng, ph)
    set_geometry(tree, other)
    fresh = digit_tree(other)
    assert all(a is b for a, b in zip(arrays, (*tree.joints, *tree.tips)))  # the kernels' arrays kept
    q = rng.uniform(ph.lower, ph.upper)
    before = points_and_jacobian(digit_tree(person_geometry(np.random.default_rng(31), ph)), q)[0]
    after, fresh_pos = points_and_jacobian(tree, q)[0], points_and_jacobian(fresh, q)[0]
    np.testing.assert_array_equal(after, fresh_pos)
    assert np.abs(after - before).max() > 1e-3  # the new lengths moved the points
