"""`--ros2-keys`: each command the mapper publishes also goes out as a ROS 2 `sensor_msgs/JointState` the way
rmw_zenoh publishes one (shared/wire/transport/rmw_zenoh.py), so a ROS 2 node on rmw_zenoh takes it from the
Zenoh network with no bridge process. Names, order and stamp are the ros2 service's (`Ros2Bridge.on_command`:
the hand's `[ros2]` table, the PH frame's capture time); the CDR is written by hand (shared/wire/messages/
ros2_cdr.py). Imported only with the option on: a mapper without it loads none of this.
"""

from __future__ import annotations

import argparse
import os
import re
from collections.abc import Mapping

import zenoh

from shared.core.errors import ParameterError
from shared.nodes.base import Rejections
from shared.nodes.ros2_bridge import HandOutput, JointStateOut, Ros2Bridge, Ros2BridgeConfig
from shared.wire.messages import JointCommand
from shared.wire.messages.ros2_cdr import JointStateCdr
from shared.wire.transport.rmw_zenoh import (
    JOINT_STATE_HASH,
    JOINT_STATE_TYPE,
    PublisherSpec,
    QoS,
    RmwZenohPublisher,
)

# The publisher's declared history: reliable, keep last 1000, as the ros2 service's publishers (a second at 1 kHz
# for a subscriber held up; rmw_zenoh itself keeps a history on the publisher side only for transient local).
QOS = QoS(depth=1000)
MAX_DOMAIN_ID = 232  # ROS 2's largest domain id


def domain_id_from(environ: Mapping[str, str]) -> int:
    """ROS_DOMAIN_ID as every ROS 2 node reads it (0 when unset)."""
    raw = environ.get("ROS_DOMAIN_ID", "").strip() or "0"
    if not raw.isdigit() or int(raw) > MAX_DOMAIN_ID:
        raise ParameterError(f"ROS_DOMAIN_ID={raw!r}: expected an integer 0..{MAX_DOMAIN_ID}")
    return int(raw)


def node_name(hand: str) -> str:
    """The ROS node name the mapper's publisher belongs to: handmap_mapper_<hand>, as ROS allows a node name."""
    return "handmap_mapper_" + re.sub(r"\W", "_", hand)


class Ros2Keys:
    """`put(command)` after the command left on handmap's key (its header stamped): the JointState of it on
    rmw_zenoh's key, or nothing if the bridge rejects it (counted in `rejections`)."""

    def __init__(
        self,
        session: zenoh.Session,
        args: argparse.Namespace,
        primary: str,
        rejections: Rejections,
        environ: Mapping[str, str] = os.environ,
    ):
        output = HandOutput(args.hand, "joint_state", args.ros2_keys_topic)
        config = Ros2BridgeConfig((output,), primary, ph_topic=None, descriptions=False)
        self.bridge = Ros2Bridge(config, rejections)
        ((name, hand),) = self.bridge.hands.items()
        self.cdr = JointStateCdr(hand.names)
        spec = PublisherSpec(
            hand.topic, JOINT_STATE_TYPE, JOINT_STATE_HASH, node_name(name), domain_id=domain_id_from(environ), qos=QOS
        )
        self.publisher = RmwZenohPublisher(session, spec)

    def put(self, command: JointCommand) -> None:
        record = self.bridge.on_command(command)
        if isinstance(record, JointStateOut):
            self.publisher.put(self.cdr.encode(record.stamp_ns, record.positions))
