"""SIGKILL each service of a running graph: the launcher's restart policy brings it back, the others reconnect by
themselves and the graph maps again. How long that took is printed (`pytest -s`), not asserted: the target is
1 s, and `handmap bench` is where speed is measured; here each wait only gives up after `GIVE_UP_S`."""

from __future__ import annotations

import os
import signal
import time

import pytest

from shared.apps.launch.graph import Graph
from shared.runtime.standby import standby_name
from shared.wire.messages import JointCommand
from tests.support import Inbox, Lines, glove_frame, glove_publish, graph_settings, until, wait_replaced

pytestmark = pytest.mark.graph


@pytest.mark.parametrize("service", ["mapper-allegro", "sim-allegro", "recorder", "metrics", "router"])
def test_a_killed_service_is_restarted_and_the_graph_maps_again(glove_graph, service: str) -> None:
    g = glove_graph
    pid = g.supervisor.pid(service)
    killed = time.monotonic()
    mark = len(g.lines)
    os.kill(pid, signal.SIGKILL)
    assert wait_replaced(g, service, mark), g.lines.tail(15)
    print(f"{service} back after {time.monotonic() - killed:.2f} s")

    def maps_again() -> bool:  # peers reconnect by themselves: publish until a frame goes all the way through
        stamp = glove_publish(g, glove_frame(g))
        mapped = g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == stamp, timeout=0.2) is not None
        return mapped and (service != "sim-allegro" or g.states.wait_for(lambda s: s.header.stamp_ns > stamp, 0.5))

    assert until(maps_again, lambda: None), f"the graph does not map after {service} was restarted"
    assert g.supervisor.pid(service) != pid


def test_a_killed_mapper_is_replaced_by_its_warm_standby_and_a_new_standby_follows(glove_graph) -> None:
    """The launcher keeps a second mapper process idle (compose's `x-handmap-standby`): at the live one's death
    that process takes the service (no new start-up: the same pid), maps the next frame, and a fresh standby is
    started beside it."""
    g, mapper = glove_graph, "mapper-allegro"
    assert g.alive.wait(standby_name(mapper), 120), g.lines.tail(15)
    standby, live = g.supervisor.standby_pid(mapper), g.supervisor.pid(mapper)
    assert standby is not None and standby != live
    killed, mark = time.monotonic(), len(g.lines)
    os.kill(live, signal.SIGKILL)

    def maps() -> bool:
        stamp = glove_publish(g, glove_frame(g))
        return g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == stamp, timeout=0.2) is not None

    assert until(maps, lambda: None), f"no command after {mapper}'s standby took over"
    print(f"{mapper}'s standby mapping after {time.monotonic() - killed:.2f} s")
    assert g.supervisor.pid(mapper) == standby  # the standby took it, not a cold start
    # The next standby is started (STANDBY_DELAY_S after the take-over) and announces itself.
    assert g.lines.wait_for("ready to take over", mark, 120), "no new standby:\n" + g.lines.tail(15)
    assert g.alive.wait(standby_name(mapper), 120), "the new standby never declared its token"
    assert g.supervisor.standby_pid(mapper) not in (None, standby, live)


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


def test_a_restarted_mappers_rejections_are_added_to_its_predecessors_in_the_summary(tmp_path) -> None:
    """Its own graph (the metrics logger writes summary.json when it stops): a bad frame rejected by the first
    mapper process, two by the one the launcher starts after its SIGKILL; the summary counts all three."""
    import json

    import zenoh

    from shared.models.hands import load_hand
    from shared.wire.messages import HandJoints, ServiceStatus
    from shared.wire.transport.channels import Outlet

    mapper = "mapper-allegro"
    settings = graph_settings("restart-counts", HANDMAP_MODE="joint", HANDMAP_OUT_DIR=str(tmp_path))
    lines = Lines()
    with Graph(services=["router", mapper, "metrics"], settings=settings, output=lines) as g:
        status, g.commands, g.lines = Inbox(ServiceStatus), Inbox(JointCommand), lines
        subs = [
            g.session.declare_subscriber(g.keys.status(mapper), status),
            g.session.declare_subscriber(g.keys.command("allegro"), g.commands),
        ]
        g.glove = Outlet(g.session, g.keys.ph_joints, "glove", latest_value=False)
        g.primary = load_hand("paradigmatic")

        def reject_bad_frame() -> None:
            bad = HandJoints(hand="paradigmatic", positions=[0.0, 0.0, 0.0])  # 3 of the PH's 20 joints
            g.glove.stamper.stamp(bad)
            since = len(lines)
            g.session.put(g.keys.ph_joints, bad.SerializeToString(), congestion_control=zenoh.CongestionControl.BLOCK)
            assert lines.wait_for("rejected ph frame (joint_count", since), lines.tail(15)

        def maps() -> bool:
            stamp = glove_publish(g, glove_frame(g))
            return g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == stamp, timeout=0.2) is not None

        assert until(maps, lambda: None), lines.tail(15)
        reject_bad_frame()
        # Two statuses that count it (one a second): the metrics logger has had the first of them.
        first = status.wait_count(2, lambda s: sum(s.rejected.values()) == 1)
        assert len(first) == 2 and first[0].started_ns > 0, [dict(s.rejected) for s in status.snapshot()]
        mark = len(lines)
        os.kill(g.supervisor.pid(mapper), signal.SIGKILL)
        assert wait_replaced(g, mapper, mark), lines.tail(15)  # its warm standby's token may never leave a gap
        assert g.alive.wait(mapper, 120), lines.tail(15)
        assert until(maps, lambda: None), f"the graph does not map after {mapper} was restarted"
        reject_bad_frame()
        reject_bad_frame()
        again = status.wait_count(2, lambda s: s.started_ns != first[0].started_ns and sum(s.rejected.values()) == 2)
        assert len(again) == 2, [(s.started_ns, dict(s.rejected)) for s in status.snapshot()]
        for sub in subs:
            sub.undeclare()
        codes = g.close()
    assert codes == dict.fromkeys(codes, 0), (codes, lines.tail(30))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["rejected_by_service"][mapper] == {"joint_count": 3}, summary["rejected_by_service"]
    assert summary["restarts_by_service"] == {mapper: 1}
