"""The recording's TF for Foxglove and ROS tools: a session's `th/<hand>/tf` channel holds every link of the
simulated hand (`<hand>/<link>`) beside the fingertips, as foxglove.FrameTransforms."""

from __future__ import annotations

import threading

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from shared.hands import load_hand
from shared.launch.graph import Graph
from shared.messages import Control, ServiceStatus
from shared.recording.reader import iter_recorded
from shared.transport.channels import Outlet
from tests.support import GIVE_UP_S, Inbox, Lines, graph_settings

pytestmark = pytest.mark.graph


def test_the_tf_channel_holds_every_link_of_the_hand(tmp_path) -> None:
    settings = graph_settings("tf", HANDMAP_RATE="200", HANDMAP_PAUSED="1", HANDMAP_OUT_DIR=str(tmp_path))
    lines = Lines()
    graph = Graph(
        services=["router", "source", "recorder", "mapper-allegro", "sim-allegro"], settings=settings, output=lines
    )
    with graph:
        seen, stamps = threading.Event(), []

        def on_tf(sample) -> None:
            msg = FrameTransforms.FromString(sample.payload.to_bytes())
            stamps.append(msg.transforms[0].timestamp.ToNanoseconds())
            seen.set()

        status = Inbox(ServiceStatus)
        subs = [
            graph.session.declare_subscriber(graph.keys.tf("allegro"), on_tf),
            graph.session.declare_subscriber(graph.keys.status("recorder"), status),
        ]
        Outlet(graph.session, graph.keys.control, "test", latest_value=False).put(
            Control(action=Control.START, scenario="tip_to_tip")
        )
        assert seen.wait(GIVE_UP_S), lines.tail()
        # A recorder status from after that transform, counting written messages: the recorder has been taking the
        # session's messages since before it (it writes all it got at its clean stop).
        after = stamps[0]
        assert status.wait_for(lambda s: s.header.stamp_ns > after and s.counters.get("messages_written", 0) > 0)
        for sub in subs:
            sub.undeclare()
    assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), (graph.exit_codes, lines.tail(30))
    records = [r for r in iter_recorded(tmp_path / "session.mcap") if r.topic.endswith("/th/allegro/tf")]
    assert records, "no tf message recorded"
    msg = FrameTransforms.FromString(records[-1].data)
    parent = {tf.child_frame_id: tf.parent_frame_id for tf in msg.transforms}
    hand = load_hand("allegro")
    assert set(parent) == {f"allegro/{link}" for link in hand.urdf.links}
    assert {parent[f"allegro/{f}_tip"] for f in hand.fingers} == {"allegro"}
    assert parent["allegro/thumb_link1"] == "allegro/thumb_base"
