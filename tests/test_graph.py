"""The service graph for real: compose.yaml's services as processes, talking over Zenoh on loopback.

Synchronised on liveliness tokens and received messages only; a port and a session name per test module.
"""

from __future__ import annotations

import os
import re
import signal
import time

import numpy as np
import pytest

from shared.launch.graph import Graph
from shared.messages import Control, HandState, JointCommand
from shared.transport.channels import Outlet
from tests.support import Inbox, graph_settings

HAND = "allegro"


@pytest.fixture(scope="module")
def graph():
    lines: list[str] = []
    settings = graph_settings("test", HANDMAP_RATE="400", HANDMAP_SCENARIO="tip_to_tip", HANDMAP_MODE="workspace")
    services = ["router", "source", f"mapper-{HAND}", f"sim-{HAND}"]
    g = Graph(services=services, settings=settings, output=lambda name, line: lines.append(f"{name}| {line}"))
    g.lines = lines
    with g:
        g.states = Inbox(HandState)
        g.commands = Inbox(JointCommand)
        g.subs = [
            g.session.declare_subscriber(g.keys.state(HAND), g.states),
            g.session.declare_subscriber(g.keys.command(HAND), g.commands),
        ]
        yield g


def thumb_touches_index(state: HandState) -> bool:
    return any(f.finger == "thumb" and "index" in f.touching for f in state.fingers)


def test_graph_comes_up_from_compose_with_every_service_alive(graph) -> None:
    assert [s.name for s in graph.specs] == ["router", "source", f"mapper-{HAND}", f"sim-{HAND}"]
    assert {"router", "source", f"mapper-{HAND}", f"sim-{HAND}"} <= graph.alive.alive
    assert all(graph.supervisor.running().values())


def test_tip_to_tip_makes_the_simulated_thumb_and_index_touch(graph) -> None:
    control = Outlet(graph.session, graph.keys.control, "test", latest_value=False)
    started = time.time_ns()
    control.put(Control(action=Control.START, scenario="tip_to_tip"))

    # The thumb meets the index 1.5 s into the motion and holds for 0.5 s.
    def gap(s: HandState) -> float:
        tips = {f.finger: np.array([f.tip_position.x, f.tip_position.y, f.tip_position.z]) for f in s.fingers}
        return float(np.linalg.norm(tips["thumb"] - tips["index"]))

    # The fingertip points themselves meet (not only the tip spheres' sides): within 3 mm in the simulation.
    state = graph.states.wait_for(
        lambda s: s.header.stamp_ns > started and thumb_touches_index(s) and gap(s) < 0.003, timeout=20
    )
    closest = min((gap(s) for s in graph.states.items if s.header.stamp_ns > started), default=None)
    assert state is not None, f"the simulated thumb and index tips never met (closest {closest} m)"
    assert state.receipts, "states carry a receipt per command received"
    receipt = state.receipts[-1]
    assert 0 < receipt.received_ns - receipt.lineage.source_stamp_ns < 1e9  # end-to-end latency under a second


def test_commands_are_finite_and_within_limits(graph) -> None:
    from shared.hands import load_hand

    hand = load_hand(HAND)
    recent = list(graph.commands.items)[-200:]
    assert len(recent) >= 50
    for command in recent:
        q = np.array(command.positions)
        assert q.shape == (hand.nq,) and np.all(np.isfinite(q))
        assert np.all(q >= hand.lower) and np.all(q <= hand.upper)


def test_a_killed_mapper_is_restarted_and_commands_resume(graph) -> None:
    name = f"mapper-{HAND}"
    pid = graph.supervisor.pid(name)
    assert graph.commands.wait_for(lambda c: c.header.publisher == name, timeout=10) is not None
    killed_at = time.time_ns()
    os.kill(pid, signal.SIGKILL)
    assert graph.alive.wait(name, 10, present=False), "the killed mapper's liveliness token stayed"
    assert graph.alive.wait(name, 60), "the mapper was not restarted:\n" + "\n".join(graph.lines[-20:])
    assert graph.supervisor.pid(name) != pid
    resumed = graph.commands.wait_for(lambda c: c.header.stamp_ns > killed_at, timeout=30)
    assert resumed is not None, "no command after the restart"
    assert resumed.header.seq < 10_000  # a new process: its sequence started again


def test_a_frame_of_the_wrong_hand_is_rejected_and_not_forwarded(graph) -> None:
    from shared.messages import HandJoints

    # Pause the source, so that the bad frame is not superseded by a good one before the mapper takes it.
    control = Outlet(graph.session, graph.keys.control, "test", latest_value=False)
    control.put(Control(action=Control.STOP))
    paused_at = time.time_ns()
    time.sleep(0.1)  # the STOP on its way; then no new frame may be mapped (held stale commands map none)
    paused_at = time.time_ns()
    assert graph.commands.wait_for(lambda c: c.lineage.source_stamp_ns > paused_at, timeout=0.5) is None
    outlet = Outlet(graph.session, graph.keys.ph_joints, "intruder", latest_value=False)
    before = len(graph.lines)
    outlet.put(HandJoints(hand="allegro", positions=[0.0] * 16))
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and not any("unknown_hand" in line for line in graph.lines[before:]):
        time.sleep(0.02)
    assert any("rejected ph frame (unknown_hand" in line for line in graph.lines[before:])
    sent_at = time.time_ns()
    fresh = graph.commands.wait_for(lambda c: c.header.stamp_ns > sent_at and not c.stale, timeout=0.5)
    assert fresh is None, "it was forwarded"


def test_sigterm_stops_every_service_with_exit_code_0(graph) -> None:
    for sub in graph.subs:
        sub.undeclare()
    codes = graph.close()
    assert codes == dict.fromkeys(codes, 0), codes
    assert set(codes) == {s.name for s in graph.specs}
    # The router, which every other service depends on, is signalled only once they have all stopped.
    router_signalled = next(i for i, line in enumerate(graph.lines) if line.startswith("router|") and "SIGTERM" in line)
    for spec in graph.specs[1:]:
        last = max(i for i, line in enumerate(graph.lines) if line.startswith(f"{spec.name}|"))
        assert last < router_signalled, (spec.name, graph.lines[last], graph.lines[router_signalled])


def test_every_stop_of_a_busy_graph_ends_with_exit_code_0(tmp_path) -> None:
    """SIGTERM reaches a random thread of each process; an untimed wait in the main thread once slept through it
    (1 stop in 3 at 1 kHz ended with an observer SIGKILLed). Three stops in a row, each within the grace time."""
    for attempt in range(3):
        settings = graph_settings(f"stops{attempt}", HANDMAP_RATE="1000", HANDMAP_OUT_DIR=str(tmp_path / str(attempt)))
        services = ["router", "source", "mapper-allegro", "sim-allegro", "recorder", "metrics"]
        graph = Graph(services=services, settings=settings, output=lambda *_: None)
        with graph:
            time.sleep(2.0)
            stopping = time.monotonic()
        took = time.monotonic() - stopping
        assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), (attempt, graph.exit_codes)
        assert took < 8.0, f"stop {attempt} took {took:.1f} s"


def test_the_simulator_ticks_lock_on_to_the_commands_phase() -> None:
    """At 1 kHz commands into 1 kHz physics the ticks settle `--phase-lead-us` (150 µs) after the commands'
    arrival. Joint mode: every frame costs about the same, so the arrivals gather at one phase. (In the hybrid
    modes IK frames arrive some 400 µs after the others; the lock then follows whichever kind dominates.)"""
    lines: list[str] = []
    settings = graph_settings("phase", HANDMAP_RATE="1000", HANDMAP_SCENARIO="tip_to_tip", HANDMAP_MODE="joint")
    graph = Graph(
        services=["router", "source", f"mapper-{HAND}", f"sim-{HAND}"],
        settings=settings,
        output=lambda name, line: lines.append(f"{name}| {line}"),
    )
    with graph:
        states = Inbox(HandState)
        sub = graph.session.declare_subscriber(graph.keys.state(HAND), states)
        assert states.wait_for(lambda s: s.physics_steps > 2000, timeout=60), "the simulator did not run 2 s"
        sub.undeclare()
    assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), graph.exit_codes
    said = [line for line in lines if line.startswith(f"sim-{HAND}|") and "phase lock:" in line]
    assert said, "the simulator did not report its phase lock"
    match = re.search(r"commands arrived (-?\d+) µs before a tick", said[-1])
    assert match, said[-1]
    # Loose bounds: this checks that the lock engaged and settled near its lead, not how tightly on a busy host.
    assert 0 < int(match.group(1)) < 450, said[-1]
