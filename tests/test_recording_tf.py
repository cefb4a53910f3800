"""The recording's TF for Foxglove and ROS tools: a session's `th/<hand>/tf` channel holds every link of the
simulated hand (`<hand>/<link>`) beside the fingertips, and its `ph/tf` channel every link of the primary hand
(`ph/<link>`), as foxglove.FrameTransforms."""

from __future__ import annotations

import threading

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from shared.apps.launch.graph import Graph
from shared.models.hands import load_hand
from shared.wire.messages import Control, ServiceStatus
from shared.wire.recording.reader import iter_recorded
from shared.wire.transport.channels import Outlet
from tests.support import GIVE_UP_S, Inbox, Lines, graph_settings

pytestmark = pytest.mark.graph


def _parents(msg: FrameTransforms) -> dict[str, str]:
    return {tf.child_frame_id: tf.parent_frame_id for tf in msg.transforms}


def _chains_to(parent: dict[str, str], frame: str, root: str) -> bool:
    for _ in range(len(parent) + 1):
        if frame == root:
            return True
        if frame not in parent:
            return False
        frame = parent[frame]
    return False


def test_the_tf_channels_hold_every_link_of_both_hands(tmp_path) -> None:
    settings = graph_settings("tf", HANDMAP_RATE="200", HANDMAP_PAUSED="1", HANDMAP_OUT_DIR=str(tmp_path))
    lines = Lines()
    graph = Graph(
        services=["router", "source", "recorder", "mapper-allegro", "sim-allegro"], settings=settings, output=lines
    )
    with graph:
        trees = {graph.keys.tf("allegro"): (threading.Event(), []), graph.keys.ph_tf: (threading.Event(), [])}

        def on_tf(sample) -> None:
            seen, stamps = trees[str(sample.key_expr)]
            msg = FrameTransforms.FromString(sample.payload.to_bytes())
            stamps.append(msg.transforms[0].timestamp.ToNanoseconds())
            seen.set()

        status = Inbox(ServiceStatus)
        subs = [graph.session.declare_subscriber(key, on_tf) for key in trees]
        subs.append(graph.session.declare_subscriber(graph.keys.status("recorder"), status))
        Outlet(graph.session, graph.keys.control, "test", latest_value=False).put(
            Control(action=Control.START, scenario="tip_to_tip")
        )
        for seen, _ in trees.values():
            assert seen.wait(GIVE_UP_S), lines.tail()
        # A recorder status from after those transforms, counting written messages: the recorder has been taking
        # the session's messages since before them (it writes all it got at its clean stop).
        after = max(stamps[0] for _, stamps in trees.values())
        assert status.wait_for(lambda s: s.header.stamp_ns > after and s.counters.get("messages_written", 0) > 0)
        for sub in subs:
            sub.undeclare()
    assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), (graph.exit_codes, lines.tail(30))
    records = list(iter_recorded(tmp_path / "session.mcap"))
    th = [r for r in records if r.topic == graph.keys.tf("allegro")]
    assert th, "no tf message recorded"
    parent = _parents(FrameTransforms.FromString(th[-1].data))
    hand = load_hand("allegro")
    assert set(parent) == {f"allegro/{link}" for link in hand.urdf.links}
    assert {parent[f"allegro/{f}_tip"] for f in hand.fingers} == {"allegro"}
    assert parent["allegro/thumb_link1"] == "allegro/thumb_base"
    assert all(_chains_to(parent, frame, "allegro") for frame in parent)
    ph = [r for r in records if r.topic == graph.keys.ph_tf]
    assert ph, "no ph/tf message recorded"
    assert {r.schema for r in ph} == {"foxglove.FrameTransforms"}  # the well-known schema Foxglove decodes
    primary = load_hand("paradigmatic")
    for record in (ph[0], ph[-1]):
        parent = _parents(FrameTransforms.FromString(record.data))
        assert set(parent) == {f"ph/{link}" for link in primary.urdf.links}  # every PH link, nothing else
        assert {parent[f"ph/{f}_tip"] for f in primary.fingers} == {"ph"}
        assert parent[f"ph/{primary.urdf.root_link}"] == "ph"
        assert parent["ph/index_link2"] == "ph/index_link1"
        assert all(_chains_to(parent, frame, "ph") for frame in parent)  # one tree, rooted at the PH's frame
