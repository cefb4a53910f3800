"""SIGKILL each service of a running graph: the launcher's restart policy brings it back, the others reconnect by
themselves and the graph maps again. The measured times are printed (`pytest -s`); the bound asserted is loose
(a noisy machine), the target is 1 s."""

from __future__ import annotations

import os
import signal
import time

import pytest

from shared.launch.graph import Graph
from shared.messages import JointCommand
from tests.support import Inbox, graph_settings
from tests.test_faults import frame, graph, publish  # noqa: F401 (graph: this module gets its own)


@pytest.mark.parametrize("service", ["mapper-allegro", "sim-allegro", "recorder", "metrics", "router"])
def test_a_killed_service_is_restarted_and_the_graph_maps_again(graph, service: str) -> None:  # noqa: F811
    g = graph
    pid = g.supervisor.pid(service)
    killed = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    assert g.alive.wait(service, 10, present=False)
    assert g.alive.wait(service, 30), "\n".join(g.lines[-15:])
    back_s = time.monotonic() - killed
    print(f"{service} back after {back_s:.2f} s")
    assert back_s < 10
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:  # peers reconnect by themselves
        stamp = publish(g, frame(g))
        mapped = g.commands.wait_for(lambda c, t=stamp: c.lineage.source_stamp_ns == t, timeout=0.2) is not None
        simulated = service != "sim-allegro" or g.states.wait_for(lambda s, t=stamp: s.header.stamp_ns > t, 0.5)
        if mapped and simulated:
            return
    pytest.fail(f"the graph does not map after {service} was restarted")


def test_a_killed_source_is_restarted_and_its_frames_are_mapped_again(tmp_path) -> None:
    """The source is left out of the graph above (there the test publishes the frames); here it plays at 200 Hz."""
    settings = graph_settings("restart", HANDMAP_MODE="joint", HANDMAP_RATE="200", HANDMAP_OUT_DIR=str(tmp_path))
    lines: list[str] = []
    services = ["router", "source", "mapper-allegro"]
    with Graph(services=services, settings=settings, output=lambda n, line: lines.append(f"{n}| {line}")) as g:
        commands = Inbox(JointCommand)
        g.session.declare_subscriber(g.keys.command("allegro"), commands)
        assert commands.wait_for(lambda c: True, timeout=30) is not None, "\n".join(lines[-15:])
        pid = g.supervisor.pid("source")
        killed_ns, killed = time.time_ns(), time.monotonic()
        os.kill(pid, signal.SIGKILL)
        assert g.alive.wait("source", 10, present=False)
        assert g.alive.wait("source", 30), "\n".join(lines[-15:])
        print(f"source back after {time.monotonic() - killed:.2f} s")
        # A frame of the new source process (its sequence starts again at 1) is mapped.
        fresh = commands.wait_for(lambda c: c.lineage.source_stamp_ns > killed_ns and not c.stale, timeout=20)
        assert fresh is not None, "\n".join(lines[-15:])
        print(f"source's frames mapped again after {time.monotonic() - killed:.2f} s")
