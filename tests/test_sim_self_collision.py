"""Self-collision in the simulator and in a session's figures, in process and deterministic.

- a command that puts two fingers through each other: the simulated fingers stop against each other (and the
  simulator reports the contact) with self-collision on, and pass through with it off;
- every built-in hand rests at its zero pose with no self-contact (the model's overlaps are left out);
- the pinch still closes: the thumb's and a finger's tips touch in the simulator, and that is no self-contact;
- the mapper's infos carry the collision step's figures, and the session's summary sums them per hand, with the
  simulator's self-contacts.
"""

from __future__ import annotations

import numpy as np
import pytest

from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.algorithms.mapping.collisions import CollisionStep
from shared.algorithms.simulation import SimulatedHand, SimulationSettings
from shared.apps.bench.collisions import ExactPairs
from shared.models.hands import load_hand
from shared.models.human.motions import tip_to_tip
from shared.nodes.figures.collisions import CollisionFigures
from shared.nodes.mapper import MapperConfig, MapperNode
from shared.wire.messages import HandJoints, HandState, MappingInfo, Stamper
from tests.test_collisions import MARGIN, TARGETS, _crossed_pose

DEPTH = 0.001  # [m] the bound: no pair of links deeper than this in each other
PRESSED = 0.002  # [m] two links pressed together by the position motors overlap this much at most in Bullet's soft
# contacts (allegro's thumb tip on the index's middle phalanx at the pinch: 1.03 mm); a link through another is
# tens of mm
SETTLE_STEPS = 1500  # physics steps (1 ms) for the hand to reach a commanded pose or stop against itself


def _reached(hand_name: str, q: np.ndarray, self_collision: bool) -> tuple[np.ndarray, list]:
    """The joints the simulated hand settles at when commanded q from its zero pose, and its self-contacts."""
    hand = load_hand(hand_name)
    with SimulatedHand(hand, SimulationSettings(self_collision=self_collision)) as sim:
        sim.command(q)
        sim.step(SETTLE_STEPS)
        return sim.joint_positions(), sim.self_contacts()


def test_crossed_fingers_stop_against_each_other_in_the_simulator() -> None:
    hand = load_hand("allegro")
    step = CollisionStep(hand, MARGIN)
    q = _crossed_pose(hand, step)
    exact = ExactPairs(hand, list(step.model.link_pairs))
    k = np.zeros(len(hand.fingers))
    try:
        passed, none = _reached("allegro", q, self_collision=False)
        stopped, contacts = _reached("allegro", q, self_collision=True)
        assert exact.distances(passed, k).min() < -0.002, "without self-collision the fingers go through"
        assert none == [], "no self-contacts are reported where self-collision is off"
        assert exact.distances(stopped, k).min() > -DEPTH, "with it, no link goes deeper than 1 mm into another"
    finally:
        exact.close()
    assert contacts, "the fingers pressed against each other are a self-contact"
    linked = {name.split("_")[0] for c in contacts for name in (c.link_a, c.link_b)}
    assert linked <= {"index", "middle"}, contacts
    assert all(0.0 < c.depth < DEPTH for c in contacts)
    assert [c.depth for c in contacts] == sorted((c.depth for c in contacts), reverse=True)


@pytest.mark.parametrize("name", TARGETS)
def test_every_builtin_hand_rests_at_its_zero_pose(name: str) -> None:
    hand = load_hand(name)
    reached, contacts = _reached(name, hand.neutral(), self_collision=True)
    assert np.abs(reached - hand.neutral()).max() < 1e-6, "a model overlap pushed the hand"
    assert contacts == []


@pytest.mark.parametrize("name", ["allegro", "dlr_hit2", "ubhand4"])
def test_the_pinch_still_touches_in_the_simulator(name: str) -> None:
    ph, th = load_hand("paradigmatic"), load_hand(name)
    mapper = Mapper(ph, th, resolve_parameters(th.config.mapping, {"mode": "workspace"}))
    session = MappingSession(mapper)
    motion = tip_to_tip(ph, ("index",))
    touched, deepest = False, 0.0
    with SimulatedHand(th) as sim:
        for t in np.arange(0.0, motion.duration, 0.005):  # 200 Hz commands, 1 kHz physics
            result = session.step(motion(float(t)), round(t * 1e9))
            sim.command(result.q)
            sim.step(5)
            touched |= ("thumb", "index") in sim.touching_fingers()
            deepest = max([deepest, *(c.depth for c in sim.self_contacts())])
    assert touched, f"{name}: the thumb and index tips never touched"
    assert deepest < PRESSED, f"{name}: a self-contact {deepest * 1e3:.2f} mm deep"


def test_the_mapper_reports_the_collision_step_in_its_infos() -> None:
    node = MapperNode(MapperConfig("allegro", overrides={"mode": "joint"}))
    stamper = Stamper("glove")
    frame = HandJoints(hand="paradigmatic", positions=load_hand("paradigmatic").neutral().tolist())
    stamper.stamp(frame, 1_000_000)
    assert node.on_frame(frame, 1_000_000) is not None
    info = node.mapping_info()
    assert info is not None and info.collision_step
    assert not info.collision_changed and info.collision_change_rad == 0.0
    step = node.session.mapper.collisions
    assert step is not None
    q = np.array(node.session.mapper.target.neutral())
    closest = step.closest(q, np.zeros(4))
    assert closest > MARGIN
    if info.HasField("collision_closest_m"):
        assert info.collision_closest_m == pytest.approx(closest)
    off = MapperNode(MapperConfig("allegro", overrides={"mode": "joint", "collision_avoidance": False}))
    assert off.on_frame(frame, 1_000_000) is not None
    info_off = off.mapping_info()
    assert info_off is not None and not info_off.collision_step and not info_off.HasField("collision_closest_m")


def test_the_session_figures_sum_collisions_per_hand() -> None:
    figures = CollisionFigures()
    assert figures.summary() == {"mapper": None, "sim": None}
    for changed, change, closest in ((False, 0.0, 0.004), (True, 0.03, 0.001), (True, 0.01, None)):
        info = MappingInfo(hand="allegro", collision_step=True, collision_changed=changed, collision_change_rad=change)
        if closest is not None:
            info.collision_closest_m = closest
        figures.add_info(info)
    figures.add_info(MappingInfo(hand="allegro"))  # the step off: not counted
    state = HandState(hand="allegro")
    figures.add_state(state)
    state.self_contacts.add(link_a="index_link3", link_b="middle_link3", depth_m=0.0004)
    figures.add_state(state)
    summary = figures.summary()
    assert summary["mapper"] == {
        "commands": 3,
        "changed_percent": pytest.approx(200 / 3),
        "largest_change_rad": 0.03,
        "closest_mm": pytest.approx(1.0),
    }
    sim = summary["sim"]
    assert sim["states"] == 2 and sim["in_contact_percent"] == 50.0 and sim["most_contacts"] == 1
    assert sim["deepest_mm"] == pytest.approx(0.4) and sim["pairs"] == {"index_link3–middle_link3": 1}
