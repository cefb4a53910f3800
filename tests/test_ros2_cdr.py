"""The hand-written JointState CDR (shared/wire/messages/ros2_cdr.py): rclpy's deserializer and rosbags' read it
back to the fields written, and rosbags' own serializer writes the same bytes."""

from __future__ import annotations

import pytest

from shared.core.errors import ParameterError
from shared.models.hands import load_hand
from shared.wire.messages.ros2_cdr import JointStateCdr

rclpy_serialization = pytest.importorskip("rclpy.serialization")
rosbags_typesys = pytest.importorskip("rosbags.typesys")

STAMP_NS = 1_766_620_800_123_456_789

# Name lists that exercise every padding: names of each length modulo 4, none, one joint, a real hand's.
CASES = [
    [],
    ["a"],
    ["ab", "c"],
    ["abc", "abcd", "abcde", "x"],
    list(load_hand("allegro").config.ros2.names),
    [str(i) for i in range(16)],  # LEAP's driver names
]


def _positions(n: int) -> list[float]:
    return [0.1 * i - 0.7 + 1e-9 * i * i for i in range(n)]


@pytest.mark.parametrize("names", CASES, ids=lambda names: f"{len(names)}_joints")
def test_rclpy_deserializes_to_the_fields_written(names: list[str]) -> None:
    from sensor_msgs.msg import JointState

    positions = _positions(len(names))
    msg = rclpy_serialization.deserialize_message(JointStateCdr(names).encode(STAMP_NS, positions), JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_766_620_800, 123_456_789)
    assert msg.header.frame_id == ""
    assert list(msg.name) == names
    assert list(msg.position) == positions  # bit for bit: float64 in, float64 out
    assert list(msg.velocity) == [] and list(msg.effort) == []


@pytest.mark.parametrize("names", CASES, ids=lambda names: f"{len(names)}_joints")
def test_rosbags_reads_it_and_writes_the_same_bytes(names: list[str]) -> None:
    store = rosbags_typesys.get_typestore(rosbags_typesys.Stores.ROS2_KILTED)
    positions = _positions(len(names))
    cdr = JointStateCdr(names).encode(STAMP_NS, positions)
    msg = store.deserialize_cdr(cdr, "sensor_msgs/msg/JointState")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_766_620_800, 123_456_789)
    assert list(msg.name) == names and msg.position.tolist() == positions
    assert len(msg.velocity) == 0 and len(msg.effort) == 0
    assert bytes(store.serialize_cdr(msg, "sensor_msgs/msg/JointState")) == cdr  # padding zeros, no trailing bytes


def test_every_message_of_a_hand_has_its_size_and_wrong_input_is_refused() -> None:
    writer = JointStateCdr(["a", "b"])
    assert len(writer.encode(0, [0.0, 1.0])) == len(writer.encode(STAMP_NS, [2.0, 3.0])) == writer.size
    with pytest.raises(ParameterError, match="JointState of 2 joints: got 3 positions"):
        writer.encode(0, [0.0, 1.0, 2.0])
    with pytest.raises(ParameterError, match="contains a NUL"):
        JointStateCdr(["a\x00b"])
