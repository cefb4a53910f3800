"""Several hosts, emulated on loopback addresses: two routers on 127.0.0.1 and 127.0.0.2, the source on the
first "host", mapper and simulator as clients of the second. Commands cross the router-to-router link."""

from __future__ import annotations

import os
import threading

import pytest
import zenoh

from shared.apps.launch.compose import ServiceSpec
from shared.apps.launch.graph import AliveWatch
from shared.apps.launch.supervisor import Supervisor
from shared.wire.messages import HandState, decode
from shared.wire.transport.config import settings_for
from shared.wire.transport.keys import Keys
from tests.support import free_port

pytestmark = pytest.mark.graph


def test_services_on_two_hosts_talk_through_their_routers() -> None:
    try:
        port_b = free_port("127.0.0.2")
    except OSError:
        pytest.skip("127.0.0.2 is not a loopback address on this machine")
    port_a = free_port("127.0.0.1")
    session = f"mh{os.getpid()}"
    a, b = f"tcp/127.0.0.1:{port_a}", f"tcp/127.0.0.2:{port_b}"
    common = {"HANDMAP_SESSION": session}
    specs = [
        ServiceSpec("router-a", ["router"], {**common, "HANDMAP_LISTEN": a}),
        ServiceSpec("router-b", ["router"], {**common, "HANDMAP_LISTEN": b, "HANDMAP_CONNECT": a}),
        ServiceSpec("source", ["source", "--rate", "200"], {**common, "HANDMAP_CONNECT": a}),
        ServiceSpec(
            "mapper-allegro",
            ["mapper", "--hand", "allegro", "--mode", "joint"],
            {**common, "HANDMAP_ZENOH_MODE": "client", "HANDMAP_CONNECT": b},
        ),
        ServiceSpec(
            "sim-allegro",
            ["sim", "--hand", "allegro"],
            {**common, "HANDMAP_ZENOH_MODE": "client", "HANDMAP_CONNECT": b},
        ),
    ]
    lines: list[str] = []
    supervisor = Supervisor(specs, output=lambda name, line: lines.append(f"{name}| {line}"))
    keys = Keys(session)
    observer_env = {"HANDMAP_ZENOH_MODE": "client", "HANDMAP_CONNECT": a}  # watching from the first host
    sessions: list[zenoh.Session] = []

    def alive(name: str, timeout: float) -> bool:
        if not sessions:
            sessions.append(zenoh.open(settings_for("observer", environ=observer_env).build()))
            sessions.append(AliveWatch(sessions[0], keys))
        return sessions[1].wait(name, timeout)

    try:
        supervisor.start(alive=alive, timeout=60)
        got = threading.Event()
        states: list[HandState] = []

        def on_state(sample: zenoh.Sample) -> None:
            state = decode(sample.payload.to_bytes(), HandState)
            if state.receipts:
                states.append(state)
                got.set()

        sub = sessions[0].declare_subscriber(keys.state("allegro"), on_state)
        assert got.wait(30), "no simulator state with commands reached the first host:\n" + "\n".join(lines[-20:])
        receipt = states[-1].receipts[-1]
        assert receipt.lineage.source_seq > 0 and receipt.received_ns > receipt.lineage.source_stamp_ns
        sub.undeclare()
    finally:
        if sessions:
            sessions[1].undeclare()
            sessions[0].close()
        codes = supervisor.stop()
    assert codes == dict.fromkeys(codes, 0), codes
