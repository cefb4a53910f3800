"""rmw_zenoh's formats (shared/wire/transport/rmw_zenoh.py) against the literal examples of ros2/rmw_zenoh's
docs/design.md, and sensor_msgs/JointState's type name and hash against what rclpy reports."""

from __future__ import annotations

import struct

import pytest

from shared.core.errors import ParameterError
from shared.wire.transport.rmw_zenoh import (
    ATTACHMENT,
    JOINT_STATE_HASH,
    JOINT_STATE_TYPE,
    PUBLISHER,
    SUBSCRIPTION,
    QoS,
    attachment,
    dds_type_name,
    entity_gid,
    entity_token,
    mangle,
    node_token,
    parse_attachment,
    topic_key,
)

# docs/design.md, "Topic and Service name mapping to Zenoh key expressions" and "Graph Cache" (demo_nodes_cpp)
STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
ADD_TWO_INTS_HASH = "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
STRING = "std_msgs::msg::dds_::String_"
ADD_TWO_INTS = "example_interfaces::srv::dds_::AddTwoInts_"


def test_topic_keys_are_the_documents_examples() -> None:
    assert topic_key(0, "/chatter", STRING, STRING_HASH) == f"0/chatter/{STRING}/{STRING_HASH}"
    assert topic_key(0, "/robot1/chatter", STRING, STRING_HASH) == f"0/robot1/chatter/{STRING}/{STRING_HASH}"
    assert (
        topic_key(2, "/add_two_ints", ADD_TWO_INTS, ADD_TWO_INTS_HASH)
        == "2/add_two_ints/example_interfaces::srv::dds_::AddTwoInts_/"
        "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a"
    )


def test_type_names_as_dds_names_them() -> None:
    assert dds_type_name("std_msgs/msg/String") == STRING
    assert dds_type_name("example_interfaces/srv/AddTwoInts") == ADD_TWO_INTS
    assert dds_type_name("sensor_msgs/msg/JointState") == JOINT_STATE_TYPE == "sensor_msgs::msg::dds_::JointState_"
    with pytest.raises(ParameterError, match="expected PACKAGE/msg/TYPE"):
        dds_type_name("sensor_msgs/JointState")


def test_node_token_is_the_documents_example() -> None:
    token = node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener")
    assert token == "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"


def test_entity_tokens_are_the_documents_examples() -> None:
    subscription = entity_token(
        SUBSCRIPTION, 2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, 10, "/", "listener", "/chatter", STRING, STRING_HASH,
        QoS(depth=10),
    )  # fmt: skip
    assert subscription == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/std_msgs::msg::dds_::String_/"
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,10:,:,:,,"
    )
    publisher = entity_token(
        PUBLISHER, 2, "8b20917502ee955ac4476e0266340d5c", 0, 10, "/", "talker", "/chatter", STRING, STRING_HASH,
        QoS(depth=7),
    )  # fmt: skip
    assert publisher == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/std_msgs::msg::dds_::String_/"
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18/::,7:,:,:,,"
    )
    server = entity_token(
        "SS", 2, "f9980ee0495eaafb3e38f0d19e2eae12", 0, 10, "/", "add_two_ints_server", "/add_two_ints", ADD_TWO_INTS,
        ADD_TWO_INTS_HASH, QoS(depth=10),
    )  # fmt: skip
    assert server == (
        "@ros2_lv/2/f9980ee0495eaafb3e38f0d19e2eae12/0/10/SS/%/%/add_two_ints_server/%add_two_ints/"
        "example_interfaces::srv::dds_::AddTwoInts_/"
        "RIHS01_e118de6bf5eeb66a2491b5bda11202e7b68f198d6f67922cf30364858239c81a/::,10:,:,:,,"
    )


def test_names_are_mangled_and_qos_fields_other_than_the_defaults_written() -> None:
    assert mangle("/handmap/allegro/joint_command") == "%handmap%allegro%joint_command"
    token = entity_token(
        PUBLISHER, 0, "ab", 1, 2, "/robots/left", "mapper", "/robots/left/cmd", STRING, STRING_HASH,
        QoS(reliability=2, durability=1, history=2, depth=42), enclave="/secure",
    )  # fmt: skip
    prefix = "@ros2_lv/0/ab/1/2/MP/%secure/%robots%left/mapper/%robots%left%cmd"
    assert token == f"{prefix}/{STRING}/{STRING_HASH}/2:1:2,:,:,:,,"
    assert QoS().key() == "::,:,:,:,,"  # rmw_zenoh's defaults: reliable, volatile, keep last 42
    with pytest.raises(ParameterError, match="namespace: empty"):
        node_token(0, "ab", 0, "", "mapper")
    with pytest.raises(ParameterError, match="entity kind 'NN'"):
        entity_token("NN", 0, "ab", 0, 1, "/", "n", "/t", STRING, STRING_HASH, QoS())


def test_attachment_is_the_documents_layout() -> None:
    gid = bytes(range(16))
    data = attachment(7, 1_700_000_000_123_456_789, gid)
    # 8 bytes sequence number (int64 LE), 8 bytes timestamp (int64 LE), 1 byte GID length (16), 16 bytes GID
    expected = (7).to_bytes(8, "little") + (1_700_000_000_123_456_789).to_bytes(8, "little") + b"\x10" + gid
    assert data == expected and len(data) == ATTACHMENT.size == 33
    back = parse_attachment(data)
    assert (back.sequence_number, back.source_timestamp_ns, back.gid) == (7, 1_700_000_000_123_456_789, gid)
    with pytest.raises(ParameterError, match="GID of 15 bytes"):
        attachment(1, 0, gid[:15])
    with pytest.raises(ParameterError, match="attachment of 32 bytes"):
        parse_attachment(data[:32])
    with pytest.raises(ParameterError, match="GID length 15"):
        parse_attachment(data[:16] + b"\x0f" + gid)


def test_gid_is_xxh3_128_of_the_token_low_half_first() -> None:
    # XXH3-128 of the empty input is 0x99aa06d3014798d8_6001c324468d497f (xxHash's reference value): rmw_zenoh
    # copies the low 64 bits, then the high 64, each in the machine's (little-endian) order.
    expected = struct.pack("<QQ", 0x6001C324468D497F, 0x99AA06D3014798D8)
    assert entity_gid("") == expected
    token = "@ros2_lv/0/ab/0/1/MP/%/%/n/%t/" + f"{STRING}/{STRING_HASH}/::,:,:,:,,"
    assert len(entity_gid(token)) == 16 and entity_gid(token) != entity_gid(token.replace("MP", "MS"))


def test_joint_state_hash_is_what_rclpy_reports(monkeypatch: pytest.MonkeyPatch) -> None:
    """The type hash a Kilted rclpy publisher of sensor_msgs/JointState declares (its endpoint info)."""
    import os

    rclpy = pytest.importorskip("rclpy")
    from sensor_msgs.msg import JointState

    monkeypatch.setenv("ROS_DOMAIN_ID", str(101 + os.getpid() % 100))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("type_hash_probe", context=context)
        node.create_publisher(JointState, "/handmap/probe/joint_command", 10)
        (info,) = node.get_publishers_info_by_topic("/handmap/probe/joint_command")
        assert info.topic_type == "sensor_msgs/msg/JointState"
        assert str(info.topic_type_hash) == JOINT_STATE_HASH
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


@pytest.mark.parametrize("command", ["run", "up"])
def test_run_and_up_pass_ros2_keys_on_to_the_mappers(command: str) -> None:
    import argparse

    from services.mapper import add_arguments
    from shared.apps.cli.main import build_parser
    from shared.apps.cli.up_cmd import ros2_settings

    def settings(*argv: str) -> tuple[list[str], dict[str, str]]:
        return ros2_settings(build_parser().parse_args([command, "--hand", "allegro", *argv]))

    assert settings("--ros2-keys") == ([], {"HANDMAP_ROS2_KEYS": "on"})  # no ros2 service needed
    profiles, with_service = settings("--ros2-keys", "--ros2")
    assert profiles == ["ros2"] and with_service["HANDMAP_ROS2_KEYS"] == "on"
    assert "HANDMAP_ROS2_KEYS" not in settings()[1]
    # ... which the mapper reads as its option (compose.yaml hands it to every mapper)
    for value in ("on", "off", None):
        parser = argparse.ArgumentParser()
        with pytest.MonkeyPatch.context() as patch:
            patch.delenv("HANDMAP_ROS2_KEYS", raising=False)
            if value is not None:
                patch.setenv("HANDMAP_ROS2_KEYS", value)
            add_arguments(parser)
        assert parser.parse_args(["--hand", "allegro"]).ros2_keys is (value == "on")
    assert parser.parse_args(["--hand", "allegro", "--ros2-keys"]).ros2_keys is True


def test_a_mapper_without_the_option_imports_none_of_it() -> None:
    import subprocess
    import sys

    from tests.support import ROOT

    code = (
        "import sys, services.mapper, services.mapper.service; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'xxhash', 'rosbags', 'sensor_msgs') "
        "or m in ('shared.wire.transport.rmw_zenoh', 'shared.nodes.ros2_bridge', 'services.mapper.ros2_keys')))"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert run.stdout.strip() == "[]", run.stdout


def test_the_ros_domain_is_read_as_ros_reads_it() -> None:
    from services.mapper.ros2_keys import domain_id_from, node_name

    assert domain_id_from({}) == 0 and domain_id_from({"ROS_DOMAIN_ID": " 42 "}) == 42
    for bad in ("-1", "233", "x"):
        with pytest.raises(ParameterError, match=rf"ROS_DOMAIN_ID='{bad}': expected an integer 0..232"):
            domain_id_from({"ROS_DOMAIN_ID": bad})
    assert node_name("dlr_hit2") == "handmap_mapper_dlr_hit2" and node_name("my-hand") == "handmap_mapper_my_hand"
