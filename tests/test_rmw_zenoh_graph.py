"""The mapper's `--ros2-keys` in a real graph (router, source, mapper, recorder as processes): a plain Zenoh
subscriber on rmw_zenoh's key expression for the hand's topic, written out here as ros2/rmw_zenoh's
docs/design.md spells it, gets every command the mapper published, each with the document's attachment, and
the liveliness tokens of its node and publisher are there in the document's format; every payload decodes with
rclpy's deserializer to a command of the session's MCAP (values, names and stamp).

No rmw_zenoh exists on this machine (no wheel of it): these are the formats an rmw_zenoh node reads, checked
against the document and against rclpy's type hash and CDR, not an rmw_zenoh node receiving them."""

from __future__ import annotations

import re
import threading
import time
from pathlib import Path

import pytest

from shared.apps.launch.graph import Graph
from shared.models.hands import load_hand
from shared.wire.messages import Control, JointCommand, ServiceStatus
from shared.wire.recording.reader import iter_recorded
from shared.wire.transport.channels import Outlet
from shared.wire.transport.rmw_zenoh import JOINT_STATE_HASH, entity_gid
from tests.support import GIVE_UP_S, Inbox, Lines, graph_settings

pytestmark = pytest.mark.graph

deserialize_message = pytest.importorskip("rclpy.serialization").deserialize_message

HAND = "allegro"
DOMAIN = 7
COMMANDS = 150  # [messages] received before the session is stopped
TYPE = "sensor_msgs::msg::dds_::JointState_"
# docs/design.md: <domain_id>/<fully_qualified_name>/<type_name>/<type_hash>, the name without its leading '/'
DATA_KEY = f"{DOMAIN}/handmap/{HAND}/joint_command/{TYPE}/{JOINT_STATE_HASH}"
# @ros2_lv/<domain_id>/<session_id>/<node_id>/<node_id>/NN/<enclave>/<namespace>/<node_name> and, for the
# publisher, .../<node_id>/<entity_id>/MP/<enclave>/<namespace>/<node_name>/<topic>/<type_name>/<type_hash>/<qos>
NODE_TOKEN = re.compile(rf"^@ros2_lv/{DOMAIN}/(?P<zid>[0-9a-f]+)/(?P<nid>\d+)/(?P=nid)/NN/%/%/handmap_mapper_{HAND}$")
PUBLISHER_TOKEN = re.compile(
    rf"^@ros2_lv/{DOMAIN}/(?P<zid>[0-9a-f]+)/(?P<nid>\d+)/(?P<eid>\d+)/MP/%/%/handmap_mapper_{HAND}/"
    rf"%handmap%{HAND}%joint_command/{re.escape(TYPE)}/{JOINT_STATE_HASH}/::,1000:,:,:,,$"
)


class RosSamples:
    """Every sample on the rmw_zenoh data key: (payload, attachment bytes, receive time [ns])."""

    def __init__(self) -> None:
        self.items: list[tuple[bytes, bytes, int]] = []
        self.cond = threading.Condition()

    def __call__(self, sample) -> None:
        received = time.time_ns()
        item = (sample.payload.to_bytes(), sample.attachment.to_bytes() if sample.attachment else b"", received)
        with self.cond:
            self.items.append(item)
            self.cond.notify_all()

    def wait_count(self, n: int) -> list[tuple[bytes, bytes, int]]:
        with self.cond:
            self.cond.wait_for(lambda: len(self.items) >= n, GIVE_UP_S)
            return list(self.items)


class RosTokens:
    """The keys of the liveliness tokens under rmw_zenoh's admin space, those declared before it included (a
    subscriber with history, waited on: one query made as soon as the mapper announced itself came back empty
    on a loaded machine, though the mapper declares these tokens first)."""

    def __init__(self) -> None:
        self.keys: set[str] = set()
        self.cond = threading.Condition()

    def __call__(self, sample) -> None:
        with self.cond:
            self.keys.add(str(sample.key_expr))
            self.cond.notify_all()

    def wait_match(self, *patterns: re.Pattern[str]) -> list[str]:
        """The keys once every pattern matches one of them (all there are, if it gave up)."""
        with self.cond:
            self.cond.wait_for(lambda: all(any(p.match(k) for k in self.keys) for p in patterns), GIVE_UP_S)
            return sorted(self.keys)


def test_every_command_on_rmw_zenohs_key_with_attachment_and_tokens(tmp_path: Path) -> None:
    from sensor_msgs.msg import JointState

    settings = graph_settings(
        "rmwz",
        HANDMAP_RATE="100",
        HANDMAP_MODE="joint",
        HANDMAP_PAUSED="1",
        HANDMAP_OUT_DIR=str(tmp_path),
        HANDMAP_ROS2_KEYS="on",
        HANDMAP_STALE_AFTER_MS="600000",  # no held commands: the counts below are the mapped frames'
        ROS_DOMAIN_ID=str(DOMAIN),
    )
    lines = Lines()
    samples = RosSamples()
    ros_tokens = RosTokens()
    graph = Graph(services=["router", "source", f"mapper-{HAND}", "recorder"], settings=settings, output=lines)
    with graph:
        session = graph.session
        assert session is not None
        status = Inbox(ServiceStatus)
        subs = [
            session.declare_subscriber(DATA_KEY, samples),
            session.declare_subscriber(graph.keys.status(f"mapper-{HAND}"), status),
        ]
        subs.append(session.liveliness().declare_subscriber("@ros2_lv/**", ros_tokens, history=True))
        tokens = ros_tokens.wait_match(NODE_TOKEN, PUBLISHER_TOKEN)
        control = Outlet(session, graph.keys.control, "test", latest_value=False)
        control.put(Control(action=Control.START, scenario="tip_to_tip"))
        assert len(samples.wait_count(COMMANDS)) >= COMMANDS, lines.tail()
        control.put(Control(action=Control.STOP))
        stopped_ns = time.time_ns()
        # The mapper's own count, from after the stop, of what it put on both keys; then every one of them here.
        final = status.wait_for(lambda s: s.header.stamp_ns > stopped_ns + 200_000_000)
        assert final is not None, lines.tail()
        published = final.counters["ros2_keys_published"]
        assert published == final.counters["commands_published"] >= COMMANDS
        received = samples.wait_count(published)
        for sub in subs:
            sub.undeclare()
    assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), (graph.exit_codes, lines.tail(30))
    assert len(received) == published  # none lost, none twice

    # Liveliness: the node's token and the publisher's, of one Zenoh session and one node.
    (node,) = [m for t in tokens if (m := NODE_TOKEN.match(t))]
    (publisher,) = [m for t in tokens if (m := PUBLISHER_TOKEN.match(t))]
    assert publisher["zid"] == node["zid"] and publisher["nid"] == node["nid"]
    assert publisher["eid"] != publisher["nid"]

    # Attachments: sequence numbers 1, 2, ... with no gap, source timestamps in order and before the receipt, one
    # 16-byte GID (rmw_zenoh's: the XXH3-128 of the publisher's token).
    gid = entity_gid(publisher.string)
    stamps = []
    for i, (_, attachment, received_ns) in enumerate(received):
        assert len(attachment) == 33 and attachment[16] == 16
        assert int.from_bytes(attachment[:8], "little", signed=True) == i + 1
        stamp = int.from_bytes(attachment[8:16], "little", signed=True)
        assert stamp <= received_ns
        stamps.append(stamp)
        assert attachment[17:] == gid
    assert stamps == sorted(stamps)

    # Payloads: each the CDR of the recorded command with the same place in the stream (names and order of the
    # hand's [ros2] table, header.stamp the PH frame's capture time).
    records = iter_recorded(tmp_path / "session.mcap")
    commands = (JointCommand.FromString(r.data) for r in records if r.topic.endswith(f"/th/{HAND}/command"))
    recorded = sorted(commands, key=lambda c: c.header.seq)
    assert [c.header.seq for c in recorded] == list(range(1, published + 1))  # the recording has every command
    table = load_hand(HAND).config.ros2
    for (payload, _, _), command in zip(received, recorded, strict=True):
        msg = deserialize_message(payload, JointState)
        assert list(msg.name) == list(table.names)
        assert list(msg.position) == [command.positions[i] for i in table.order]
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == command.lineage.source_stamp_ns
        assert msg.header.frame_id == "" and len(msg.velocity) == len(msg.effort) == 0
