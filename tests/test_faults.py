"""Fault injection against the real graph: bad input rejected and counted (never forwarded), stale input held,
the velocity limit, bad commands kept from the simulator, observers that stall while the command path goes on
(SIGKILLed services: test_restarts.py).

The test process plays the glove: the graph has no source, so each frame it publishes is the only input.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from shared.hands import load_hand
from shared.human.motions import open_pose
from shared.launch.graph import Graph
from shared.messages import SCHEMA_VERSION, HandJoints, HandState, JointCommand, ServiceStatus
from shared.transport.channels import Outlet
from tests.support import Inbox, graph_settings

HAND = "allegro"
SERVICES = ["router", f"mapper-{HAND}", f"sim-{HAND}", "recorder", "metrics"]


@pytest.fixture(scope="module")
def graph(tmp_path_factory: pytest.TempPathFactory):
    lines: list[str] = []
    out = tmp_path_factory.mktemp("faults")
    settings = graph_settings("faults", HANDMAP_MODE="joint", HANDMAP_OUT_DIR=str(out))
    g = Graph(services=SERVICES, settings=settings, output=lambda name, line: lines.append(f"{name}| {line}"))
    g.lines, g.out = lines, out
    with g:
        g.commands, g.states, g.status = Inbox(JointCommand), Inbox(HandState), Inbox(ServiceStatus)
        g.subs = [
            g.session.declare_subscriber(g.keys.command(HAND), g.commands),
            g.session.declare_subscriber(g.keys.state(HAND), g.states),
            g.session.declare_subscriber(g.keys.status_all, g.status),
        ]
        g.glove = Outlet(g.session, g.keys.ph_joints, "glove", latest_value=False)
        g.primary = load_hand("paradigmatic")
        yield g


def frame(g, q: np.ndarray | None = None) -> HandJoints:
    return HandJoints(hand="paradigmatic", positions=(open_pose(g.primary) if q is None else q).tolist())


def publish(g, message: HandJoints) -> int:
    """Publish a frame as the glove; return its stamp [ns]."""
    g.glove.put(message)
    return message.header.stamp_ns


def send_good(g) -> int:
    """Publish one good frame; return its stamp once its command has arrived."""
    stamp = publish(g, frame(g))
    got = g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == stamp and not c.stale, timeout=5)
    assert got is not None, "a good frame was not mapped"
    return stamp


def wait_line(g, text: str, since: int, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(text in line for line in g.lines[since:]):
            return True
        time.sleep(0.01)
    return False


def serialized(message) -> bytes:
    return message.SerializeToString()


def test_bad_frames_are_rejected_counted_and_never_forwarded(graph) -> None:
    g = graph
    send_good(g)
    send_good(g)  # the glove's sequence is past 2 (1 is allowed again: a restarted publisher)
    stamper = g.glove.stamper

    def stamped(message, *, seq: int | None = None, stamp_ns: int | None = None, version: int | None = None):
        stamper.stamp(message)
        if seq is not None:
            message.header.seq = seq
        if stamp_ns is not None:
            message.header.stamp_ns = stamp_ns
        if version is not None:
            message.header.schema_version = version
        return serialized(message)

    nq = g.primary.nq
    now = time.time_ns()
    cases = {
        "undecodable": b"\xff\xff\xff\xff not a protobuf",
        "wrong_type": stamped(JointCommand(hand=HAND, positions=[0.0] * 16)),
        "schema_version": stamped(frame(g), version=SCHEMA_VERSION + 1),
        "nonfinite": stamped(HandJoints(hand="paradigmatic", positions=[float("nan")] + [0.0] * (nq - 1))),
        "joint_count": stamped(HandJoints(hand="paradigmatic", positions=[0.0] * (nq - 1))),
        "unknown_hand": stamped(HandJoints(hand="no_such_hand", positions=[0.0] * nq)),
        "joint_names": stamped(HandJoints(hand="paradigmatic", joint_names=["x"] * nq, positions=[0.0] * nq)),
        "out_of_range": stamped(HandJoints(hand="paradigmatic", positions=[10.0] * nq)),
        "sequence": stamped(frame(g), seq=2),
        "timestamp": stamped(frame(g), stamp_ns=now + 10_000_000_000),
        "oversized": b"\x0a" + b"\x00" * 70_000,
    }
    cases["truncated"] = stamped(frame(g))[:-7]  # a valid header, the positions cut short
    for reason, payload in cases.items():
        since = len(g.lines)
        g.session.put(g.keys.ph_joints, payload)
        want = "undecodable" if reason == "truncated" else reason
        assert wait_line(g, f"rejected ph frame ({want}", since), f"{reason}: no rejection logged"
    stamp = send_good(g)  # good frames around the bad ones are mapped as usual
    assert g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == stamp, timeout=1) is not None
    # Nothing but good frames was mapped: every fresh command descends from a frame of the glove's own stamps.
    fresh = [c for c in g.commands.snapshot() if not c.stale]
    assert all(c.lineage.source_stamp_ns <= time.time_ns() for c in fresh)
    assert all(np.all(np.isfinite(c.positions)) for c in fresh)
    # Counted by reason in the mapper's status (1 Hz).
    time.sleep(1.2)
    status = [s for s in g.status.snapshot() if s.service == f"mapper-{HAND}"][-1]
    for reason in cases:
        want = "undecodable" if reason == "truncated" else reason
        assert status.rejected.get(want, 0) >= 1, (reason, dict(status.rejected))


def test_bad_commands_never_reach_the_simulated_hand(graph) -> None:
    g = graph
    th = load_hand(HAND)
    intruder = Outlet(g.session, g.keys.command(HAND), "intruder", latest_value=False)
    cases = {
        "nonfinite": JointCommand(hand=HAND, positions=[float("inf")] * th.nq),
        "out_of_limits": JointCommand(hand=HAND, positions=(th.upper + 0.3).tolist()),
        "joint_count": JointCommand(hand=HAND, positions=[0.0] * (th.nq + 1)),
        "unknown_hand": JointCommand(hand="dlr_hit2", positions=[0.0] * th.nq),
    }
    for reason, command in cases.items():
        since = len(g.lines)
        intruder.put(command)
        assert wait_line(g, f"rejected command ({reason}", since), reason
    time.sleep(0.3)
    for state in g.states.snapshot()[-20:]:
        q = np.array(state.positions)
        assert np.all(np.isfinite(q)) and np.all(q >= th.lower - 0.02) and np.all(q <= th.upper + 0.02)


def test_stale_input_is_held_and_resumes_velocity_limited(graph) -> None:
    g = graph
    for _ in range(20):
        publish(g, frame(g))
        time.sleep(0.005)
    last = send_good(g)
    stopped = time.time_ns()
    held = g.commands.wait_for(lambda c: c.stale and c.header.stamp_ns > stopped, timeout=2)
    assert held is not None, "no stale command after the frames stopped"
    assert 40e6 <= held.header.stamp_ns - stopped <= 400e6, (held.header.stamp_ns - stopped) / 1e6
    assert held.lineage.source_stamp_ns == last  # the last command, held
    assert g.states.wait_for(lambda s: s.command_stale and s.header.stamp_ns > stopped, timeout=2) is not None
    # Input returns far away (a closed fist): the first command moves at most max_joint_velocity · 20 ms.
    closed = g.primary.lower + 0.8 * (g.primary.upper - g.primary.lower)
    resumed_at = time.time_ns()
    publish(g, frame(g, closed))
    first = g.commands.wait_for(lambda c: not c.stale and c.header.stamp_ns > resumed_at, timeout=5)
    assert first is not None
    step = np.abs(np.array(first.positions) - np.array(held.positions)).max()
    assert 0 < step <= 10.0 * 0.02 + 1e-9, step
    assert g.states.wait_for(lambda s: not s.command_stale and s.header.stamp_ns > first.header.stamp_ns, 2)


def test_stalled_observers_do_not_delay_the_command_path(graph) -> None:
    """Recorder and metrics logger frozen (SIGSTOP) for 2 s: frames at 200 Hz are still mapped on time."""
    g = graph
    pids = [g.supervisor.pid("recorder"), g.supervisor.pid("metrics")]
    put_s: list[float] = []
    stop = threading.Event()

    def glove() -> None:
        while not stop.is_set():
            t0 = time.perf_counter()
            publish(g, frame(g))
            put_s.append(time.perf_counter() - t0)
            time.sleep(0.005)

    thread = threading.Thread(target=glove)
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    try:
        started = time.time_ns()
        thread.start()
        time.sleep(2.0)
        stop.set()
        thread.join()
    finally:
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
    mapped = [c for c in g.commands.snapshot() if not c.stale and c.lineage.source_stamp_ns > started]
    assert len(mapped) > 0.8 * len(put_s), (len(mapped), len(put_s))
    latency_ms = np.array([(c.header.stamp_ns - c.lineage.source_stamp_ns) / 1e6 for c in mapped])
    assert np.percentile(latency_ms, 50) < 20, np.percentile(latency_ms, 50)
    assert max(put_s) < 0.5, f"the glove's put blocked for {max(put_s):.3f} s"


def test_rejections_reach_the_summary(graph) -> None:
    g = graph
    for sub in g.subs:
        sub.undeclare()
    codes = g.close()
    assert codes == dict.fromkeys(codes, 0), codes
    summary = json.loads((g.out / "summary.json").read_text())
    assert summary["rejected"] >= 12, summary["rejected"]
    assert summary["rejected_by_reason"].get("out_of_range", 0) >= 1, summary["rejected_by_reason"]
