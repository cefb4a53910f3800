"""Fault injection against the real graph: bad input rejected and counted (never forwarded), stale input held,
the velocity limit, bad commands kept from the simulator, observers that stall while the command path goes on
(SIGKILLed services: test_restarts.py).

The test process plays the glove (conftest's `glove_graph`: no source), so each frame it publishes is the only
input. Synchronised on messages and log lines only; no assertion depends on how fast the machine is.
"""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest
import zenoh

from shared.apps.launch.graph import Graph
from shared.models.hands import load_hand
from shared.wire.messages import SCHEMA_VERSION, HandJoints, JointCommand, ServiceStatus
from shared.wire.transport.channels import Outlet
from tests.support import Inbox, Lines, glove_frame, glove_publish, glove_send_good, graph_settings

pytestmark = pytest.mark.graph

HAND = "allegro"
STALE_AFTER_NS = 50_000_000  # the mapper's default --stale-after (50 ms)
MAX_JOINT_VELOCITY = 10.0  # [rad/s] the mapping's default max_joint_velocity
MAX_DT_S = 0.02  # [s] the longest frame step the velocity limit allows for


def send_reliably(session: zenoh.Session, key: str, payload: bytes) -> None:
    """A bad payload as the services' reliable publishers send: blocking, never dropped. A plain put may be
    dropped under congestion (seen beside two CPU burners: the 70 KB oversized frame, fragmented, never came)."""
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)


def serialized(message) -> bytes:
    return message.SerializeToString()


def bad_ph_payloads(g) -> dict[str, bytes]:
    """One payload per reason the mapper rejects a PH frame for, stamped as the glove's."""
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
        "schema_version": stamped(glove_frame(g), version=SCHEMA_VERSION + 1),
        "nonfinite": stamped(HandJoints(hand="paradigmatic", positions=[float("nan")] + [0.0] * (nq - 1))),
        "joint_count": stamped(HandJoints(hand="paradigmatic", positions=[0.0] * (nq - 1))),
        "unknown_hand": stamped(HandJoints(hand="no_such_hand", positions=[0.0] * nq)),
        "joint_names": stamped(HandJoints(hand="paradigmatic", joint_names=["x"] * nq, positions=[0.0] * nq)),
        "out_of_range": stamped(HandJoints(hand="paradigmatic", positions=[10.0] * nq)),
        "sequence": stamped(glove_frame(g), seq=2),
        "timestamp": stamped(glove_frame(g), stamp_ns=now + 10_000_000_000),
        "oversized": b"\x0a" + b"\x00" * 70_000,
    }
    cases["truncated"] = stamped(glove_frame(g))[:-7]  # a valid header, the positions cut short
    return cases


def reason_logged(reason: str) -> str:
    return "undecodable" if reason == "truncated" else reason


def test_bad_frames_are_rejected_counted_and_never_forwarded(glove_graph) -> None:
    g = glove_graph
    # The glove's sequence is past 2 (1 is allowed again: a restart); the fixture's warm-up frames were good too.
    good = [*g.warm_up, glove_send_good(g), glove_send_good(g)]
    cases = bad_ph_payloads(g)
    for reason, payload in cases.items():
        since = len(g.lines)
        send_reliably(g.session, g.keys.ph_joints, payload)
        assert g.lines.wait_for(f"rejected ph frame ({reason_logged(reason)}", since), f"{reason}: no rejection logged"
    good.append(glove_send_good(g))  # good frames around the bad ones are mapped as usual
    # Nothing but good frames was mapped: every fresh command descends from one of the glove's good frames.
    fresh = [c for c in g.commands.snapshot() if not c.stale]
    assert {c.lineage.source_stamp_ns for c in fresh} <= set(good), "a command descends from a rejected frame"
    assert all(np.all(np.isfinite(c.positions)) for c in fresh)
    # Counted by reason in the mapper's status (sent once a second): wait for one that counts them all.
    mapper = f"mapper-{HAND}"
    status = g.status.wait_for(
        lambda s: s.service == mapper and all(s.rejected.get(reason_logged(r), 0) >= 1 for r in cases)
    )
    last = [s for s in g.status.snapshot() if s.service == mapper][-1:]
    assert status is not None, dict(last[0].rejected) if last else "no mapper status"


def test_bad_commands_never_reach_the_simulated_hand(glove_graph) -> None:
    g = glove_graph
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
        assert g.lines.wait_for(f"rejected command ({reason}", since), reason
    rejected_all = time.time_ns()
    # A state the simulator published after the last rejection: it has gone on, and no bad command moved it.
    assert g.states.wait_for(lambda s: s.header.stamp_ns > rejected_all) is not None, g.lines.tail()
    for state in g.states.snapshot():
        q = np.array(state.positions)
        assert np.all(np.isfinite(q)) and np.all(q >= th.lower - 0.02) and np.all(q <= th.upper + 0.02)


def test_stale_input_is_held_and_resumes_velocity_limited(glove_graph) -> None:
    g = glove_graph
    for _ in range(20):
        glove_publish(g, glove_frame(g))
    last = glove_send_good(g)
    held = g.commands.wait_for(lambda c: c.stale and c.lineage.source_stamp_ns == last)
    assert held is not None, "no stale command after the frames stopped"
    # Causality, not speed: the mapper cannot call the input stale before --stale-after has passed since the last
    # frame (published at `last`, received later still); how much later it says so depends on the machine.
    assert held.header.stamp_ns - last >= STALE_AFTER_NS, (held.header.stamp_ns - last) / 1e6
    assert g.states.wait_for(lambda s: s.command_stale and s.header.stamp_ns > held.header.stamp_ns) is not None
    # Input returns far away (a closed fist): the first command moves at most max_joint_velocity · 20 ms (the
    # frame step the limit allows for is capped there, however long the input was away).
    closed = g.primary.lower + 0.8 * (g.primary.upper - g.primary.lower)
    back = glove_publish(g, glove_frame(g, closed))
    first = g.commands.wait_for(lambda c: not c.stale and c.lineage.source_stamp_ns == back)
    assert first is not None
    step = np.abs(np.array(first.positions) - np.array(held.positions)).max()
    assert 0 < step <= MAX_JOINT_VELOCITY * MAX_DT_S + 1e-9, step
    assert g.states.wait_for(lambda s: not s.command_stale and s.header.stamp_ns > first.header.stamp_ns)


def test_a_burst_of_frames_is_mapped_in_order_up_to_the_newest(glove_graph) -> None:
    """Frames sent back to back (a source tick that woke late sends two; a hiccup of the machine, a few) wait for
    the mapper (services/mapper FRAME_BACKLOG): each is mapped in order, unless it has waited longer than
    `BACKLOG_AGE_NS` behind a newer one (on a loaded machine: then superseded); the newest is always mapped."""
    g = glove_graph
    glove_send_good(g)
    burst = [glove_publish(g, glove_frame(g)) for _ in range(4)]
    last = g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == burst[-1])
    assert last is not None, g.lines.tail()
    mapped = [c.lineage.source_stamp_ns for c in g.commands.snapshot() if c.lineage.source_stamp_ns in burst]
    assert mapped == sorted(mapped) and mapped[-1] == burst[-1], (mapped, burst)
    print(f"mapped {len(mapped)} of a burst of {len(burst)}")


def test_stalled_observers_do_not_hold_up_the_command_path(glove_graph) -> None:
    """Recorder and metrics logger frozen (SIGSTOP) while the glove publishes 400 frames: every put returns, and
    the last frame is mapped while they are still frozen; the commands come in the frames' order."""
    g = glove_graph
    pids = [g.supervisor.pid("recorder"), g.supervisor.pid("metrics")]
    for pid in pids:
        os.kill(pid, signal.SIGSTOP)
    try:
        stamps = []
        for _ in range(400):
            stamps.append(glove_publish(g, glove_frame(g)))
            time.sleep(0.005)  # the stimulus' pacing (~200 Hz); no assertion depends on how long it really took
        mapped_last = g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == stamps[-1] and not c.stale)
        frozen = all(psutil_status(pid) == "stopped" for pid in pids)
    finally:
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
    assert mapped_last is not None, "the last frame was not mapped while the observers were stopped"
    assert frozen, "an observer was running again before the last frame was mapped"
    published = set(stamps)
    sources = [c.lineage.source_stamp_ns for c in g.commands.snapshot() if c.lineage.source_stamp_ns in published]
    sources = [s for i, s in enumerate(sources) if i == 0 or s != sources[i - 1]]  # held repeats of one frame
    assert sources == sorted(sources) and len(set(sources)) == len(sources), "commands out of the frames' order"


def psutil_status(pid: int) -> str:
    import psutil

    return psutil.Process(pid).status()


def test_rejections_reach_the_summary(tmp_path) -> None:
    """Its own graph (the metrics logger writes summary.json when it stops): one bad frame of each kind."""
    lines = Lines()
    settings = graph_settings("summary", HANDMAP_MODE="joint", HANDMAP_OUT_DIR=str(tmp_path))
    mapper = f"mapper-{HAND}"
    with Graph(services=["router", mapper, "metrics"], settings=settings, output=lines) as g:
        status, g.commands, g.lines = Inbox(ServiceStatus), Inbox(JointCommand), lines
        subs = [
            g.session.declare_subscriber(g.keys.status(mapper), status),
            g.session.declare_subscriber(g.keys.command(HAND), g.commands),
        ]
        g.glove = Outlet(g.session, g.keys.ph_joints, "glove", latest_value=False)
        g.primary = load_hand("paradigmatic")
        glove_send_good(g)
        glove_send_good(g)  # the glove's sequence past 2, for the "sequence" case
        for reason, payload in bad_ph_payloads(g).items():
            since = len(lines)
            send_reliably(g.session, g.keys.ph_joints, payload)
            assert lines.wait_for(f"rejected ph frame ({reason_logged(reason)}", since), reason
        # Two statuses that count all 12 (one a second): the metrics logger has had the first of them.
        counted = status.wait_count(2, lambda s: sum(s.rejected.values()) == 12)
        assert len(counted) == 2, [dict(s.rejected) for s in status.snapshot()]
        for sub in subs:
            sub.undeclare()
        codes = g.close()
    assert codes == dict.fromkeys(codes, 0), (codes, lines.tail(30))
    summary = json.loads((tmp_path / "summary.json").read_text())
    by_mapper = summary["rejected_by_service"][mapper]  # (the observers count the frames they cannot decode too)
    assert sum(by_mapper.values()) == 12 and by_mapper["out_of_range"] == 1, by_mapper
    assert summary["rejected"] >= 12 and summary["rejected_by_reason"]["out_of_range"] >= 1, summary["rejected"]
