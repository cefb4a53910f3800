"""The command's velocity limit is each joint's own (the lower of `max_joint_velocity` and the hand's URDF speed),
and a static input gives a static command: in process, on the motion's own clock."""

from __future__ import annotations

import numpy as np
import pytest

from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.algorithms.mapping.mapper import LIMIT_DT_MAX
from shared.models.hands import load_hand
from shared.models.human.motions import APPROACH, HOLD, closing, rod_pinch, tip_to_tip

TARGETS = ("three_finger", "allegro", "dlr_hit2", "ubhand4")


@pytest.fixture(scope="module")
def primary():
    return load_hand("paradigmatic")


@pytest.mark.parametrize("name", TARGETS)
def test_a_joints_top_speed_is_its_urdfs_through_the_couplings(name: str) -> None:
    hand = load_hand(name)
    limits = hand.velocity_limits
    assert limits.shape == (hand.nq,) and np.all(limits > 0)
    urdf_speeds = np.array([hand.urdf.joint(j).velocity for j in hand.full_joint_names])
    q = hand.mid_range()
    for i in range(hand.nq):  # one driver at its top speed for 1 s: no joint it moves beyond its own limit
        moved = np.abs(hand.full_positions(q + limits[i] * np.eye(hand.nq)[i]) - hand.full_positions(q))
        assert np.all(moved <= urdf_speeds * (1 + 1e-12)), hand.joint_names[i]
    for i, joint in enumerate(hand.joint_names):
        assert limits[i] <= hand.urdf.joint(joint).velocity, joint


@pytest.mark.parametrize("name", TARGETS)
def test_the_commands_start_from_the_hand_at_rest(primary, name: str) -> None:
    """The first command is one step (a pause's, LIMIT_DT_MAX) from the rest pose, the next ones come on at the
    joints' top speeds, and the command comes to rest at the mapping of the held input: where that mapping needs
    no collision correction, the stateless solve's own pose, bit for bit."""
    target = load_hand(name)
    mapper = Mapper(primary, target, resolve_parameters(target.config.mapping, {"mode": "joint"}))
    half = closing(primary)
    q_ph = half(half.duration / 2)  # every flexion halfway: joints ~0.7 rad from rest
    rate = 200.0
    session = MappingSession(mapper)
    q = np.array([session.step(q_ph, round(i / rate * 1e9)).q for i in range(round(2.0 * rate))])
    top = target.velocity_limits
    first = np.abs(q[0] - target.neutral())
    assert np.all(first <= top * LIMIT_DT_MAX * (1 + 1e-9)) and first.max() == pytest.approx(top.max() * LIMIT_DT_MAX)
    assert np.all(np.abs(np.diff(q, axis=0)) * rate <= top * (1 + 1e-9))
    assert np.abs(q[-1] - q[-2]).max() < 1e-12  # arrived, and still
    free = mapper.solve(q_ph).q
    if mapper.collisions is not None and mapper.collisions.last_rounds == 0:
        assert np.array_equal(q[-1], free)


def test_no_joint_runs_faster_than_the_hand_can(primary) -> None:
    """The built-in hands' URDFs give 6 rad/s, under the 10 of `max_joint_velocity`: the command's steps reach
    6 rad/s and go no faster."""
    target = load_hand("allegro")
    params = resolve_parameters(target.config.mapping, {"mode": "workspace"})
    assert params.max_joint_velocity > target.velocity_limits.max()
    session = MappingSession(Mapper(primary, target, params))
    motion = tip_to_tip(primary, ("index",))
    rate = 200.0
    q = np.array([session.step(motion(i / rate), round(i / rate * 1e9)).q for i in range(round(2.0 * rate))])
    steps = np.abs(np.diff(q, axis=0)) * rate  # [rad/s]
    assert np.all(steps <= target.velocity_limits * (1 + 1e-9))
    assert steps.max() == pytest.approx(target.velocity_limits.max(), rel=1e-9)  # the limit binds


@pytest.mark.parametrize(
    ("name", "mode", "rate"),
    [("dlr_hit2", "workspace", 200.0), ("ubhand4", "distance", 200.0), ("three_finger", "distance", 1000.0)],
)
def test_a_held_pinch_is_a_still_command(primary, name: str, mode: str, rate: float) -> None:
    """The PH holds the rod pinch still: so does the command, once it has arrived (before, the IK's orientation
    steps and position steps undid each other at the box's edge: 0.016, 0.03 and 0.006 rad a frame here)."""
    target = load_hand(name)
    session = MappingSession(Mapper(primary, target, resolve_parameters(target.config.mapping, {"mode": mode})))
    pinch = rod_pinch(primary)
    held_from = round((APPROACH + 0.1) * rate)
    q = [session.step(pinch(i / rate), round(i / rate * 1e9)).q for i in range(round((APPROACH + HOLD) * rate))]
    assert np.abs(np.diff(q[held_from:], axis=0)).max() <= 1e-9
