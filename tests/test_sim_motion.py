"""How the simulated hand moves from one command to the next, in process and deterministic (physics steps, no
clock): along the straight joint-space segment, every joint arriving together, at the joints' top speeds; and so a
person's hand at a camera's 30 frames a second drives no simulated finger into another between the commands.

A position motor given the whole step at once runs each joint at its own force-limited pace: the hand's path
bends through joint space, and fingers clear of each other at both commands can meet between them (dlr_hit2 on
the clip below: 0.45 % of physics steps deeper than 1 mm, 2.5 mm; allegro 0.16 %, 1.6 mm)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.fitting.fit import KeypointFitter
from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.algorithms.simulation import SimulatedHand
from shared.models.hands import load_hand
from shared.models.human.keypoint_files import load_keypoints
from tests.test_collisions import TARGETS

KEYPOINTS = Path(__file__).parent / "data" / "human" / "keypoints_mediapipe.npz"
DEPTH = 1e-3  # [m] the bound: no pair of links deeper than this in each other

MOVED = 0.05  # [rad] joints that move at least this far are compared along the way
ON_SEGMENT = 0.02  # the joints' fractions of their way done differ by at most this at every step (a bent path: ~1)
ARRIVED = 0.01  # [rad] every joint this close to the command
TIMESTEP_S = 1e-3


def _far_pose(hand) -> np.ndarray:
    """A pose half the range away from rest, each joint a different share of its range: a step whose joints
    need different times at the same speed."""
    return hand.clamp(hand.neutral() + 0.5 * (hand.upper - hand.lower) * np.linspace(0.2, 1.0, hand.nq))


@pytest.mark.parametrize("name", TARGETS)
def test_a_step_is_run_along_the_segment_at_the_top_speeds(name: str) -> None:
    hand = load_hand(name)
    start, goal = hand.neutral(), _far_pose(hand)
    way = goal - start
    moving = np.abs(way) > MOVED
    top_speed_s = float(np.max(np.abs(way) / hand.velocity_limits))  # [s] the slowest joint's time at its top speed
    with SimulatedHand(hand) as sim:
        sim.reset(start)
        sim.command(goal)
        arrived_step = None
        for step in range(1, int(3 * top_speed_s / TIMESTEP_S)):
            sim.step(1)
            q = sim.joint_positions()
            done = (q - start)[moving] / way[moving]
            assert done.max() - done.min() <= ON_SEGMENT, (step, done)
            if arrived_step is None and np.max(np.abs(q - goal)) < ARRIVED:
                arrived_step = step
        assert arrived_step is not None
        # At the top speeds, no slower: the motors follow the setpoint a few steps behind.
        assert arrived_step * TIMESTEP_S == pytest.approx(top_speed_s, abs=0.01)
        assert np.max(np.abs(sim.joint_positions() - goal)) < 1e-6


def test_a_command_on_the_way_turns_the_hand_from_where_it_is() -> None:
    """A new command before the last one is reached: the setpoint turns from where it got to, with no jump back."""
    hand = load_hand("allegro")
    start, far = hand.neutral(), _far_pose(hand)
    with SimulatedHand(hand) as sim:
        sim.reset(start)
        sim.command(far)
        sim.step(20)
        halfway = sim.joint_positions()
        sim.command(start)
        sim.step(1)
        # One step's move at most (the top speeds' 1 ms, and the motors' lag behind their setpoint).
        assert np.max(np.abs(sim.joint_positions() - halfway) - hand.velocity_limits * TIMESTEP_S) < 0.01
        sim.step(int(1.0 / TIMESTEP_S))
        assert np.max(np.abs(sim.joint_positions() - start)) < 1e-6


@pytest.fixture(scope="module")
def person() -> list[tuple[np.ndarray, int]]:
    """The real clip's PH joints [rad] and capture stamps [ns], 30 frames a second."""
    recording = load_keypoints(KEYPOINTS)
    fitter = KeypointFitter(load_hand("paradigmatic"))
    return [(fitter.fit(p, float(t)).q, round(float(t) * 1e9)) for p, t in zip(recording.points, recording.times)]


@pytest.mark.parametrize("name", TARGETS)
def test_a_persons_hand_drives_no_simulated_finger_into_another(name: str, person) -> None:
    """Each command of the mapped clip applied for its frame's time (1 ms physics steps), as the simulator
    service applies them: at no step a self-contact deeper than 1 mm."""
    ph, th = load_hand("paradigmatic"), load_hand(name)
    session = MappingSession(Mapper(ph, th, resolve_parameters(th.config.mapping, {})))
    deepest, steps = 0.0, 0
    with SimulatedHand(th) as sim:
        sim.reset(th.neutral())
        for (q, stamp), (_, following) in zip(person, [*person[1:], person[-1]]):
            sim.command(session.step(q, stamp).q)
            for _ in range(max(1, round((following - stamp) * 1e-9 / TIMESTEP_S))):
                sim.step(1)
                steps += 1
                deepest = max([deepest, *(contact.depth for contact in sim.self_contacts())])
    assert steps > 15_000  # the whole clip (~20 s)
    assert deepest <= DEPTH, f"{name}: {deepest * 1e3:.2f} mm"
