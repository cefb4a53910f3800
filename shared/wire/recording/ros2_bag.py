"""A recorded session as a ROS 2 bag (rosbag2 folder, MCAP storage, CDR serialization), for ROS tools (`ros2 bag
play`, rviz2, PlotJuggler, Foxglove's ROS views) that know `sensor_msgs` and `tf2_msgs` but not handmap's protobuf.

What goes in, each message once, with the recording's times:

    handmap/<s>/ph/joints          HandJoints        /handmap/ph/joint_states      sensor_msgs/msg/JointState
    handmap/<s>/ph/left/joints     HandJoints        /handmap/ph_left/joint_states sensor_msgs/msg/JointState
    handmap/<s>/th/<hand>/command  JointCommand      /handmap/<hand>/joint_command sensor_msgs/msg/JointState
    handmap/<s>/th/<hand>/state    HandState         /handmap/<hand>/joint_states  sensor_msgs/msg/JointState
    handmap/<s>/th/<hand>/tf       FrameTransforms   /tf                           tf2_msgs/msg/TFMessage
    handmap/<s>/ph/[left/]tf       FrameTransforms   /tf                           tf2_msgs/msg/TFMessage

A message's `header.stamp` is its own time: a handmap message's header stamp (the MCAP publish time the recorder
wrote), a transform's `timestamp`; the bag's log time of each message is its MCAP log time (when the recorder
received it). Joint names are the PH frame's own, else the recording's `joint_names/<hand>` metadata record, else
the hand's canonical actuated order from its model (a recording made before the records existed); a hand whose
names cannot be found, or do not match the vector's length, gets messages without names, counted in `unnamed`.
The other streams (mapping info, keypoints, fits, control, status) have no ROS counterpart here and are left out.
The observers' batches (`batch/<stream>`) are never in a recording: the recorder's observer unpacks each batch and
writes its messages on their own stream's channel (with the batch's arrival as their log time), so reading a
stream's channel exports each of its messages once.

`rosbags` (pure Python, the `ros2` extra) writes the bag: no ROS installation is needed.
"""

from __future__ import annotations

import contextlib
import json
import shutil
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from rosbags.interfaces import Connection
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from shared.core.errors import HandmapError
from shared.models.hands import load_hand
from shared.wire.messages import HandJoints, HandState, JointCommand
from shared.wire.recording.reader import decode_recorded, iter_recorded, session_info
from shared.wire.recording.writer import JOINT_NAMES_RECORD, RecordingError
from shared.wire.transport.keys import ph_key_side, th_stream
from shared.wire.transport.ros2_topics import PH_JOINT_STATES_TOPIC, ros_name_token, side_topic

# Kilted's message definitions; JointState, TFMessage and their parts are the same since Foxy (the type hashes in
# the bag are Kilted's, which Jazzy and later check).
TYPESTORE = get_typestore(Stores.ROS2_KILTED)
BAG_VERSION: Literal[9] = 9  # the rosbag2 metadata version of Jazzy and later
JOINT_STATE = "sensor_msgs/msg/JointState"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_TOPIC = "/tf"
_JOINT_NAMES_PREFIX = JOINT_NAMES_RECORD.format(hand="")

_Time = TYPESTORE.types["builtin_interfaces/msg/Time"]
_Header = TYPESTORE.types["std_msgs/msg/Header"]
_JointState = TYPESTORE.types[JOINT_STATE]
_TFMessage = TYPESTORE.types[TF_MESSAGE]
_TransformStamped = TYPESTORE.types["geometry_msgs/msg/TransformStamped"]
_Transform = TYPESTORE.types["geometry_msgs/msg/Transform"]
_Vector3 = TYPESTORE.types["geometry_msgs/msg/Vector3"]
_Quaternion = TYPESTORE.types["geometry_msgs/msg/Quaternion"]
_NO_VALUES = np.zeros(0, dtype=np.float64)


@dataclass
class BagExport:
    """What `export_ros2_bag` wrote: messages per bag topic, and per recorded stream the messages taken from it."""

    path: Path
    topics: dict[str, int] = field(default_factory=dict)  # bag topic -> messages
    streams: dict[str, int] = field(default_factory=dict)  # recorded key -> messages exported
    unnamed: dict[str, int] = field(default_factory=dict)  # bag topic -> JointState messages without joint names

    @property
    def messages(self) -> int:
        return sum(self.topics.values())

    def as_dict(self) -> dict:
        return {
            "path": str(self.path),
            "messages": self.messages,
            "topics": self.topics,
            "streams": self.streams,
            "unnamed": self.unnamed,
        }


def bag_topic(key: str) -> str | None:
    """The bag topic of a recorded stream's key (any session), or None for a stream the bag leaves out."""
    ph = ph_key_side(key)
    if ph is not None:
        side, kind = ph
        return {"joints": side_topic(PH_JOINT_STATES_TOPIC, side), "tf": TF_TOPIC}.get(kind)
    th = th_stream(key)
    if th is None:
        return None
    hand, stream = th
    if stream == "tf":
        return TF_TOPIC
    suffix = {"command": "joint_command", "state": "joint_states"}.get(stream)
    return f"/handmap/{ros_name_token(hand)}/{suffix}" if suffix else None


def _time(stamp_ns: int) -> Any:
    seconds, nanoseconds = divmod(int(stamp_ns), 1_000_000_000)
    return _Time(sec=seconds, nanosec=nanoseconds)


def _joint_state(stamp_ns: int, names: list[str], positions) -> object:
    return _JointState(
        header=_Header(stamp=_time(stamp_ns), frame_id=""),
        name=names,
        position=np.asarray(positions, dtype=np.float64),
        velocity=_NO_VALUES,  # handmap's commands and states carry positions only
        effort=_NO_VALUES,
    )


def _tf_message(transforms: FrameTransforms) -> object:
    return _TFMessage(
        transforms=[
            _TransformStamped(
                header=_Header(
                    stamp=_Time(sec=t.timestamp.seconds, nanosec=t.timestamp.nanos), frame_id=t.parent_frame_id
                ),
                child_frame_id=t.child_frame_id,
                transform=_Transform(
                    translation=_Vector3(x=t.translation.x, y=t.translation.y, z=t.translation.z),
                    rotation=_Quaternion(x=t.rotation.x, y=t.rotation.y, z=t.rotation.z, w=t.rotation.w),
                ),
            )
            for t in transforms.transforms
        ]
    )


class _JointNames:
    """Each hand's joint names, in the order of its vectors: the recording's records, else the hand's model."""

    def __init__(self, metadata: dict[str, dict[str, str]]):
        self._names: dict[str, list[str] | None] = {}
        for name, record in metadata.items():
            if name.startswith(_JOINT_NAMES_PREFIX) and "joint_names" in record:
                hand = record.get("hand") or name.removeprefix(_JOINT_NAMES_PREFIX)
                self._names[hand] = list(json.loads(record["joint_names"]))

    def of(self, hand: str) -> list[str] | None:
        if hand not in self._names:
            try:
                self._names[hand] = list(load_hand(hand).joint_names)
            except HandmapError:  # a hand given by path, not found here: its messages go without names
                self._names[hand] = None
        return self._names[hand]


def export_ros2_bag(session_mcap: Path, out: Path) -> BagExport:
    """Write the session `session_mcap` as the rosbag2 folder `out` (which must not exist). Raises RecordingError
    when the recording cannot be read, holds none of the exported streams, or `out` exists; a bag left half
    written by an error is removed."""
    session_mcap, out = Path(session_mcap), Path(out)
    if out.exists():
        raise RecordingError(f"{out}: exists already; a bag is a new folder (choose another path or remove it)")
    info = session_info(session_mcap)
    topics = {key: topic for key in info.channels if (topic := bag_topic(key)) is not None}  # recorded -> bag
    if not topics:
        raise RecordingError(
            f"{session_mcap}: no PH joints, target-hand commands, states or transforms to export "
            f"(its streams: {', '.join(sorted(info.channels)) or 'none'})"
        )
    _check_topics_distinct(list(topics))
    names = _JointNames(info.metadata)
    result = BagExport(out)
    writer = Writer(out, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
    try:
        writer.open()
        writer.set_custom_data("handmap.recording", str(session_mcap))
        connections: dict[str, Connection] = {}
        bag_topics: Counter[str] = Counter()
        streams: Counter[str] = Counter()
        unnamed: Counter[str] = Counter()
        for record in iter_recorded(session_mcap, topics=list(topics)):
            topic = topics[record.topic]
            try:
                message = decode_recorded(record)
            except Exception as exc:  # the recorder writes only what decodes: this file was changed or damaged
                raise RecordingError(
                    f"{record.topic}: message {record.sequence} at {record.log_time_ns} ns does not decode ({exc})"
                ) from None
            if isinstance(message, FrameTransforms):
                ros, kind = _tf_message(message), TF_MESSAGE
            else:
                ros, kind = _joint_state_of(record.topic, message, names), JOINT_STATE
                if not ros.name and len(ros.position):
                    unnamed[topic] += 1
            connection = connections.get(topic)
            if connection is None:
                connection = connections[topic] = writer.add_connection(topic, kind, typestore=TYPESTORE)
            writer.write(connection, record.log_time_ns, TYPESTORE.serialize_cdr(ros, kind))
            bag_topics[topic] += 1
            streams[record.topic] += 1
        writer.close()
    except BaseException:
        with contextlib.suppress(Exception):  # the error is the one to report, not a failing close after it
            writer.close()
        shutil.rmtree(out, ignore_errors=True)
        raise
    result.topics, result.streams, result.unnamed = dict(bag_topics), dict(streams), dict(unnamed)
    return result


def _joint_state_of(stream: str, message, names: _JointNames):
    """A JointState of a PH frame, a command or a state; names only where they fit the vector's length."""
    if isinstance(message, HandJoints):
        joint_names = list(message.joint_names) or names.of(message.hand)
    elif isinstance(message, JointCommand | HandState):
        th = th_stream(stream)
        joint_names = names.of(message.hand or (th[0] if th else ""))
    else:
        raise RecordingError(f"{stream}: a {type(message).__name__} where joints were expected")
    positions = message.positions
    fitting = joint_names if joint_names is not None and len(joint_names) == len(positions) else []
    return _joint_state(message.header.stamp_ns, fitting, positions)


def _check_topics_distinct(keys: list[str]) -> None:
    """Two hands whose names differ only in characters ROS does not allow would share a bag topic."""
    by_topic: dict[str, set[str]] = {}
    for key in keys:
        th = th_stream(key)
        topic = bag_topic(key)
        if th is not None and topic is not None and topic != TF_TOPIC:
            by_topic.setdefault(topic, set()).add(th[0])
    clashes = {topic: sorted(hands) for topic, hands in by_topic.items() if len(hands) > 1}
    if clashes:
        detail = "; ".join(f"{', '.join(hands)} -> {topic}" for topic, hands in clashes.items())
        raise RecordingError(f"hands whose names become the same ROS topic: {detail}")
