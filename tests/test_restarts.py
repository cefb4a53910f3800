"""SIGKILL each service of a running graph: the launcher's restart policy brings it back, the others reconnect by
themselves and the graph maps again. The measured times are printed (`pytest -s`); the bound asserted is loose
(a noisy machine), the target is 1 s."""

from __future__ import annotations

import os
import signal
import time

import pytest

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
