"""SIGKILL each service of a running graph: the launcher's restart policy brings it back, the others reconnect by
themselves and the graph maps again. How long that took is printed (`pytest -s`), not asserted: the target is
1 s, and `handmap bench` is where speed is measured; here each wait only gives up after `GIVE_UP_S`."""

from __future__ import annotations

import os
import signal
import time

import pytest

from shared.apps.launch.graph import Graph
from shared.wire.messages import JointCommand
from tests.support import Inbox, Lines, glove_frame, glove_publish, graph_settings, until

pytestmark = pytest.mark.graph


@pytest.mark.parametrize("service", ["mapper-allegro", "sim-allegro", "recorder", "metrics", "router"])
def test_a_killed_service_is_restarted_and_the_graph_maps_again(glove_graph, service: str) -> None:
    g = glove_graph
    pid = g.supervisor.pid(service)
    killed = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    assert g.alive.wait(service, 60, present=False), f"{service}'s liveliness token stayed"
    assert g.alive.wait(service, 120), g.lines.tail(15)
    assert g.supervisor.pid(service) != pid
    print(f"{service} back after {time.monotonic() - killed:.2f} s")

    def maps_again() -> bool:  # peers reconnect by themselves: publish until a frame goes all the way through
        stamp = glove_publish(g, glove_frame(g))
        mapped = g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == stamp, timeout=0.2) is not None
        return mapped and (service != "sim-allegro" or g.states.wait_for(lambda s: s.header.stamp_ns > stamp, 0.5))

    assert until(maps_again, lambda: None), f"the graph does not map after {service} was restarted"


def test_a_killed_source_is_restarted_and_its_frames_are_mapped_again(tmp_path) -> None:
    """The source is left out of the glove graph (there the test publishes the frames); here it plays at 200 Hz."""
    settings = graph_settings("restart", HANDMAP_MODE="joint", HANDMAP_RATE="200", HANDMAP_OUT_DIR=str(tmp_path))
    lines = Lines()
    with Graph(services=["router", "source", "mapper-allegro"], settings=settings, output=lines) as g:
        commands = Inbox(JointCommand)
        g.session.declare_subscriber(g.keys.command("allegro"), commands)
        assert commands.wait_for(lambda c: True) is not None, lines.tail(15)
        pid = g.supervisor.pid("source")
        killed_ns, killed = time.time_ns(), time.monotonic()
        os.kill(pid, signal.SIGKILL)
        assert g.alive.wait("source", 60, present=False)
        assert g.alive.wait("source", 120), lines.tail(15)
        print(f"source back after {time.monotonic() - killed:.2f} s")
        # A frame of the new source process (its sequence starts again at 1) is mapped.
        fresh = commands.wait_for(lambda c: c.lineage.source_stamp_ns > killed_ns and not c.stale)
        assert fresh is not None, lines.tail(15)
        print(f"source's frames mapped again after {time.monotonic() - killed:.2f} s")
