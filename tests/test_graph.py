"""The service graph for real: compose.yaml's services as processes, talking over Zenoh on loopback.

Synchronised on liveliness tokens, received messages and log lines only; a port and a session name per graph.
No assertion depends on how fast the machine is (speed: `handmap bench pipeline`).
"""

from __future__ import annotations

import os
import re
import signal
import time

import numpy as np
import pytest

from shared.apps.launch.graph import Graph
from shared.wire.messages import Control, HandJoints, HandState, JointCommand
from shared.wire.transport.channels import Outlet
from tests.support import Inbox, Lines, graph_settings, wait_replaced

pytestmark = pytest.mark.graph

HAND = "allegro"
SERVICES = ["router", "source", f"mapper-{HAND}", f"sim-{HAND}"]


@pytest.fixture(scope="module")
def graph():
    """The graph playing tip-to-tip at 400 Hz in workspace mode; stopped (exit codes 0) when the module is done."""
    lines = Lines()
    settings = graph_settings("test", HANDMAP_RATE="400", HANDMAP_SCENARIO="tip_to_tip", HANDMAP_MODE="workspace")
    g = Graph(services=SERVICES, settings=settings, output=lines)
    g.lines = lines
    with g:
        g.states = Inbox(HandState)
        g.commands = Inbox(JointCommand)
        subs = [
            g.session.declare_subscriber(g.keys.state(HAND), g.states),
            g.session.declare_subscriber(g.keys.command(HAND), g.commands),
        ]
        yield g
        for sub in subs:
            sub.undeclare()
        codes = g.close()
    assert codes == dict.fromkeys(codes, 0), (codes, lines.tail(30))


def thumb_touches_index(state: HandState) -> bool:
    return any(f.finger == "thumb" and "index" in f.touching for f in state.fingers)


def test_graph_comes_up_from_compose_with_every_service_alive(graph) -> None:
    assert [s.name for s in graph.specs] == SERVICES
    assert set(SERVICES) <= graph.alive.alive
    assert all(graph.supervisor.running().values())


def test_tip_to_tip_makes_the_simulated_thumb_and_index_touch(graph) -> None:
    control = Outlet(graph.session, graph.keys.control, "test", latest_value=False)
    started = time.time_ns()
    control.put(Control(action=Control.START, scenario="tip_to_tip"))

    # The thumb meets the index 1.5 s into the motion and holds for 0.5 s.
    def gap(s: HandState) -> float:
        tips = {f.finger: np.array([f.tip_position.x, f.tip_position.y, f.tip_position.z]) for f in s.fingers}
        return float(np.linalg.norm(tips["thumb"] - tips["index"]))

    # The fingertip points themselves meet (not only the tip spheres' sides): within 4 mm in the simulation. The tip
    # points lie on the tips' collision spheres (12 mm, allegro), which collide now that the simulator's
    # self-collision is on: pressed together at an angle, the points stop a few mm apart where the surfaces meet.
    state = graph.states.wait_for(lambda s: s.header.stamp_ns > started and thumb_touches_index(s) and gap(s) < 0.004)
    closest = min((gap(s) for s in graph.states.snapshot() if s.header.stamp_ns > started), default=None)
    assert state is not None, f"the simulated thumb and index tips never met (closest {closest} m)"
    # States carry a receipt per command received since the state before (none, if no command came in between).
    commanded = graph.states.wait_for(lambda s: s.header.stamp_ns > started and len(s.receipts) > 0)
    assert commanded is not None, "no state carries a command receipt"
    receipt = commanded.receipts[-1]
    assert receipt.received_ns > receipt.lineage.source_stamp_ns  # received after the frame it descends from


def test_commands_are_finite_and_within_limits(graph) -> None:
    from shared.models.hands import load_hand

    hand = load_hand(HAND)
    recent = graph.commands.wait_count(50)
    assert len(recent) >= 50, len(recent)
    for command in recent:
        q = np.array(command.positions)
        assert q.shape == (hand.nq,) and np.all(np.isfinite(q))
        assert np.all(q >= hand.lower) and np.all(q <= hand.upper)


def test_a_frame_of_the_wrong_hand_is_rejected_and_not_forwarded(graph) -> None:
    # Pause the source, so that the bad frame is not superseded by a good one before the mapper takes it; once the
    # mapper holds (a stale command), no frame is in flight. The source plays again afterwards.
    control = Outlet(graph.session, graph.keys.control, "test", latest_value=False)
    paused_at = time.time_ns()
    control.put(Control(action=Control.STOP))
    try:
        assert graph.commands.wait_for(lambda c: c.stale and c.header.stamp_ns > paused_at) is not None, "no hold"
        outlet = Outlet(graph.session, graph.keys.ph_joints, "intruder", latest_value=False)
        before = len(graph.lines)
        bad = HandJoints(hand="allegro", positions=[0.0] * 16)
        outlet.put(bad)
        assert graph.lines.wait_for("rejected ph frame (unknown_hand", before), graph.lines.tail()
        # The mapper has gone on holding since (a stale command stamped after the rejection), and nothing it sent
        # descends from the bad frame.
        logged_at = time.time_ns()
        assert graph.commands.wait_for(lambda c: c.stale and c.header.stamp_ns > logged_at) is not None
        assert not [c for c in graph.commands.snapshot() if c.lineage.source_stamp_ns == bad.header.stamp_ns]
    finally:
        control.put(Control(action=Control.START, scenario="tip_to_tip"))


def test_a_killed_mapper_is_restarted_and_commands_resume(graph) -> None:
    name = f"mapper-{HAND}"
    Outlet(graph.session, graph.keys.control, "test", latest_value=False).put(
        Control(action=Control.START, scenario="tip_to_tip")
    )  # (the source plays, whatever ran before)
    pid = graph.supervisor.pid(name)
    assert graph.commands.wait_for(lambda c: c.header.publisher == name) is not None
    killed_at, mark = time.time_ns(), len(graph.lines)
    os.kill(pid, signal.SIGKILL)
    # The launcher's replacement: its warm standby, or a cold start where none was up yet.
    assert wait_replaced(graph, name, mark), "the mapper was not restarted:\n" + graph.lines.tail()
    resumed = graph.commands.wait_for(lambda c: c.header.stamp_ns > killed_at)
    assert resumed is not None, "no command after the restart"
    assert resumed.header.seq < 10_000  # a new process: its sequence started again
    assert graph.supervisor.pid(name) != pid


def router_goes_last(lines: list[str], names: list[str]) -> None:
    """The router, which every other service depends on, is signalled only once they have all stopped."""
    router_signalled = next(i for i, line in enumerate(lines) if line.startswith("router|") and "SIGTERM" in line)
    for name in names:
        if name == "router":
            continue
        last = max(i for i, line in enumerate(lines) if line.startswith(f"{name}|"))
        assert last < router_signalled, (name, lines[last], lines[router_signalled])


def test_every_stop_of_a_busy_graph_ends_with_exit_code_0(tmp_path) -> None:
    """SIGTERM reaches a random thread of each process; an untimed wait in the main thread once slept through it
    (1 stop in 3 at 1 kHz ended with an observer SIGKILLed). Three stops in a row of a graph whose commands reach
    the simulator, each with every exit code 0 (a service still running after the grace time is SIGKILLed: -9)
    and the router stopped last."""
    services = ["router", "source", "mapper-allegro", "sim-allegro", "recorder", "metrics"]
    for attempt in range(3):
        settings = graph_settings(f"stops{attempt}", HANDMAP_RATE="1000", HANDMAP_OUT_DIR=str(tmp_path / str(attempt)))
        lines = Lines()
        graph = Graph(services=services, settings=settings, output=lines)
        with graph:
            states = Inbox(HandState)
            sub = graph.session.declare_subscriber(graph.keys.state(HAND), states)
            assert states.wait_for(lambda s: len(s.receipts) > 0) is not None, lines.tail()  # busy: commands flow
            sub.undeclare()
        assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), (attempt, graph.exit_codes, lines.tail(30))
        router_goes_last(list(lines), services)


def test_the_simulator_ticks_lock_on_to_the_commands_phase() -> None:
    """At 1 kHz commands into 1 kHz physics the ticks settle `--phase-lead-us` (150 µs) after the commands'
    arrival. Joint mode: every frame costs about the same, so the arrivals gather at one phase. (In the hybrid
    modes IK frames arrive some 400 µs after the others; the lock then follows whichever kind dominates.)
    How tightly it settles depends on the host's load (test_pacing.py checks the lock itself, deterministically):
    here, that the lock is on, and that a phase it reports lies within ±half the period (on a host busy enough to
    spread the arrivals over the period it reports none, rightly)."""
    lines = Lines()
    settings = graph_settings("phase", HANDMAP_RATE="1000", HANDMAP_SCENARIO="tip_to_tip", HANDMAP_MODE="joint")
    graph = Graph(services=SERVICES, settings=settings, output=lines)
    with graph:
        states = Inbox(HandState)
        sub = graph.session.declare_subscriber(graph.keys.state(HAND), states)
        assert states.wait_for(lambda s: s.physics_steps > 2000), "the simulator did not run 2 s"
        sub.undeclare()
    assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), graph.exit_codes
    said = [line for line in lines if line.startswith(f"sim-{HAND}|") and "phase lock:" in line]
    assert said, "the simulator did not report its phase lock"
    assert "phase lock: off" not in said[-1], said[-1]
    match = re.search(r"commands arrived (-?\d+) µs before a tick", said[-1])
    assert match or "no steady command phase" in said[-1], said[-1]
    if match:
        assert -500 <= int(match.group(1)) <= 500, said[-1]  # a signed phase within half the 1 ms period
