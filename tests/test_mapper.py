"""The mapper's equations and promises: continuity of the gains, exact joint phase, determinism, safety, errors."""

from __future__ import annotations

import numpy as np
import pytest

from shared.algorithms.mapping import Mapper, MappingParameters, MappingSession, resolve_parameters
from shared.algorithms.mapping.gains import distance_gain, workspace_gain
from shared.core.errors import JointVectorError, ParameterError
from shared.models.hands import load_hand
from shared.models.human.motions import tip_to_tip

TARGETS = ("three_finger", "allegro", "dlr_hit2", "ubhand4")


@pytest.fixture(scope="module")
def primary():
    return load_hand("paradigmatic")


def test_distance_gain_is_continuous_at_both_radii() -> None:
    r_in, r_out, eps = 0.015, 0.045, 1e-9
    assert distance_gain(np.array([r_in - eps]), r_in, r_out)[0] == pytest.approx(1.0)
    assert distance_gain(np.array([r_in + eps]), r_in, r_out)[0] == pytest.approx(1.0, abs=1e-9)
    assert distance_gain(np.array([r_out - eps]), r_in, r_out)[0] == pytest.approx(0.0, abs=1e-9)
    assert distance_gain(np.array([r_out + eps]), r_in, r_out)[0] == 0.0
    d = np.linspace(0, 0.06, 6001)
    assert np.abs(np.diff(distance_gain(d, r_in, r_out))).max() < 1e-3


def test_workspace_gain_maps_f_to_k() -> None:
    assert workspace_gain(np.array([0.0, 0.5, 1.0])) == pytest.approx([0.0, 0.5, 1.0])


def test_workspace_transition_is_one_inside_zero_outside_and_continuous(primary) -> None:
    mapper = Mapper(primary, load_hand("allegro"), MappingParameters(mode="workspace"))
    ws = mapper.workspace
    pair = ws.ws.pairs[0]
    g = pair.ph_hull.centroid
    direction = pair.ph_hull.vertices[0] - g
    ts = np.linspace(0.0, 2.5, 2501)
    pts = g + ts[:, None] * direction
    f = ws.transition(pts, np.zeros(len(pts), dtype=np.intp))
    rho = pair.ph_hull.gauge(pts)
    # 1 on H up to the one grid cell (one voxel) across which the tabulated f is interpolated
    assert np.allclose(f[rho <= 0.5], 1.0, atol=1e-9)
    assert f[rho <= 1.0].min() > 0.8
    assert np.all(f[rho >= mapper.params.s + 0.1] == 0.0)
    assert np.abs(np.diff(f)).max() < 0.05  # no jump along the ray


def test_workspace_transition_is_zero_far_outside_its_grid_and_refuses_a_grid_without_zero_border(primary) -> None:
    import dataclasses

    from shared.algorithms.mapping.workspace import WorkspaceCartesian

    target = load_hand("allegro")
    mapper = Mapper(primary, target, MappingParameters(mode="workspace"))
    ws = mapper.workspace
    pair = ws.ws.pairs[0]
    far = pair.ph_hull.centroid + np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1.0]])
    assert np.all(ws.transition(far, np.zeros(len(far), dtype=np.intp)) == 0.0)  # clamped onto the zero border
    grid = pair.grid.copy()
    grid[0, grid.shape[1] // 2, grid.shape[2] // 2] = 0.5
    broken = dataclasses.replace(ws.ws, pairs=(dataclasses.replace(pair, grid=grid), *ws.ws.pairs[1:]))
    with pytest.raises(ValueError, match="border"):
        WorkspaceCartesian(primary, target, broken)


@pytest.mark.parametrize("hand", TARGETS)
def test_joint_mode_is_the_joint_map_exactly(primary, hand: str) -> None:
    # without the collision step, which changes a joint map that puts fingers through each other (dlr_hit2's at
    # the PH's mid-range: tests/test_collisions.py)
    mapper = Mapper(primary, load_hand(hand), MappingParameters(mode="joint", collision_avoidance=False))
    q = primary.mid_range()
    result = mapper.solve(q)
    assert np.array_equal(result.q, mapper.joint_map(q))
    assert np.all(result.k == 0)


@pytest.mark.parametrize("mode", ["distance", "workspace", "cartesian"])
def test_commands_are_finite_within_limits_and_deterministic(primary, mode: str) -> None:
    th = load_hand("allegro")
    mapper = Mapper(primary, th, resolve_parameters(th.config.mapping, {"mode": mode}))
    motion = tip_to_tip(primary, ("index",))
    runs = []
    for _ in range(2):
        session = MappingSession(mapper)
        out = [session.step(motion(t)).q for t in np.linspace(0, motion.duration, 200)]
        runs.append(np.array(out))
    assert np.array_equal(runs[0], runs[1])  # bitwise
    assert np.all(np.isfinite(runs[0]))
    assert np.all(runs[0] >= th.lower) and np.all(runs[0] <= th.upper)


def test_k_zero_fingers_get_the_joint_map_exactly(primary) -> None:
    th = load_hand("dlr_hit2")
    mapper = Mapper(primary, th, MappingParameters(mode="distance"))
    from shared.models.human.motions import open_pose

    q = open_pose(primary)
    result = mapper.solve(q)
    q_map = mapper.joint_map(q)
    for row, finger in enumerate(th.fingers):
        if result.k[row] == 0:
            cols = th.finger_joint_index[finger]
            assert np.array_equal(result.q[cols], q_map[cols])
    assert result.k[th.fingers.index("thumb")] == 1.0  # eq. 17


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"r_in": 0.05, "r_out": 0.04}, "r_in must be smaller than r_out"),
        ({"s": 1.0}, "s must be > 1"),
        ({"mode": "magic"}, "mode must be one of"),
        ({"voxel": float("nan")}, "voxel must be a finite number"),
    ],
)
def test_inconsistent_parameters_are_rejected(changes: dict, message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        resolve_parameters({}, changes)


def test_unknown_parameter_is_rejected() -> None:
    with pytest.raises(ParameterError, match="unknown mapping parameter 'r_inner'"):
        resolve_parameters({}, {"r_inner": 0.01})


def test_bad_primary_vectors_are_rejected(primary) -> None:
    mapper = Mapper(primary, load_hand("allegro"), MappingParameters(mode="distance"))
    with pytest.raises(JointVectorError, match="expected \\(20,\\)"):
        mapper.solve(np.zeros(16))
    q = primary.mid_range().copy()
    q[0] = np.inf
    with pytest.raises(JointVectorError, match="non-finite"):
        mapper.solve(q)


def test_primary_tip_to_tip_contacts_really_touch(primary) -> None:
    motion = tip_to_tip(primary)
    for i, finger in enumerate(("index", "middle", "ring", "little")):
        t = i * 3.5 + 1.5 + 0.25  # the middle of each hold
        tips = primary.tip_positions(motion(t))
        assert np.linalg.norm(tips[0] - tips[primary.fingers.index(finger)]) < 1e-5
