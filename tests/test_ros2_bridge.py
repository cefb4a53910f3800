"""The ros2 service's node in process: hand.toml's [ros2] table, commands and PH frames as ROS records, /tf."""

from __future__ import annotations

import math
import shutil
import time
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from shared.core.errors import HandConfigError, ParameterError
from shared.models.hands import builtin_hands_dir, load_hand
from shared.nodes.base import Rejections
from shared.nodes.ros2_bridge import (
    ArrayOut,
    HandOutput,
    JointStateOut,
    Ros2Bridge,
    Ros2BridgeConfig,
    TrajectoryOut,
)
from shared.wire.messages import HandJoints, JointCommand, Stamper

# LEAP-style: the driver's joints are "0".."15", in an order of its own (index first, thumb last).
LEAP_NAMES = {
    "index_abd": "0", "index_mcp": "1", "index_pip": "2", "index_dip": "3",
    "middle_abd": "4", "middle_mcp": "5", "middle_pip": "6", "middle_dip": "7",
    "ring_abd": "8", "ring_mcp": "9", "ring_pip": "10", "ring_dip": "11",
    "thumb_rot": "12", "thumb_abd": "13", "thumb_mcp": "14", "thumb_dip": "15",
}  # fmt: skip
LEAP_ORDER = [str(i) for i in range(16)]


def ros2_table(names: dict[str, str], order: list[str] | None = None) -> str:
    text = "\n[ros2]\njoint_names = { " + ", ".join(f'{k} = "{v}"' for k, v in names.items()) + " }\n"
    if order is not None:
        text += "joint_order = [" + ", ".join(f'"{n}"' for n in order) + "]\n"
    return text


@pytest.fixture
def leap_like(tmp_path: Path) -> Path:
    """Allegro's folder with a LEAP-style [ros2] table."""
    dst = tmp_path / "allegro"
    shutil.copytree(builtin_hands_dir() / "allegro", dst)
    with (dst / "hand.toml").open("a") as f:
        f.write(ros2_table(LEAP_NAMES, LEAP_ORDER))
    return dst


def with_table(tmp_path: Path, table: str) -> Path:
    dst = tmp_path / "hand"
    shutil.copytree(builtin_hands_dir() / "allegro", dst)
    with (dst / "hand.toml").open("a") as f:
        f.write(table)
    return dst


def test_no_table_means_the_urdf_names_in_canonical_order() -> None:
    hand = load_hand("allegro")
    assert hand.config.ros2.names == hand.joint_names
    assert hand.config.ros2.order == tuple(range(hand.nq))


def test_table_renames_and_reorders(leap_like: Path) -> None:
    ros2 = load_hand(leap_like).config.ros2
    hand = load_hand(leap_like)
    assert ros2.names == tuple(LEAP_ORDER)
    assert [hand.joint_names[i] for i in ros2.order][:2] == ["index_abd", "index_mcp"]
    assert hand.joint_names[ros2.order[12]] == "thumb_rot"


@pytest.mark.parametrize(
    ("table", "error"),
    [
        ('\n[ros2]\njoint_names = { no_such_joint = "x" }\n', r"joint_names\.no_such_joint: unknown URDF joint"),
        ('\n[ros2]\njoint_names = { index_abd = "a", index_mcp = "a" }\n', r"duplicate ROS name 'a'"),
        ('\n[ros2]\njoint_names = { index_abd = "index_mcp" }\n', r"duplicate ROS name 'index_mcp'"),
        ("\n[ros2]\njoint_names = { index_abd = 3 }\n", r"joint_names\.index_abd must be a non-empty string"),
        ('\n[ros2]\njoint_order = ["index_abd"]\n', r"joint_order leaves out \['thumb_rot'"),
        ('\n[ros2]\njoint_order = ["nope"]\n', r"joint_order names \['nope'\]"),
        ("\n[ros2]\njoint_nmes = {}\n", r"unknown field\(s\) \['joint_nmes'\]"),
        ('\n[ros2]\njoint_names = "0"\n', r"joint_names must be a table of URDF joint"),
    ],
)
def test_bad_tables_name_the_field(tmp_path: Path, table: str, error: str) -> None:
    with pytest.raises(HandConfigError, match=error):
        load_hand(with_table(tmp_path, table))


def test_order_listing_a_joint_twice(tmp_path: Path) -> None:
    names = list(load_hand("allegro").joint_names)
    with pytest.raises(HandConfigError, match=r"joint_order lists \['index_abd'\] more than once"):
        load_hand(with_table(tmp_path, ros2_table({}, [*names[:-1], "index_abd"])))


def command(hand, q, source_stamp_ns: int, stamper: Stamper) -> JointCommand:
    msg = JointCommand(hand=hand.name, positions=list(q))
    msg.lineage.source_stamp_ns = source_stamp_ns
    stamper.stamp(msg)
    return msg


@pytest.mark.parametrize("kind", ["joint_state", "array", "trajectory"])
def test_command_becomes_the_chosen_type_in_the_tables_order(leap_like: Path, kind: str) -> None:
    hand = load_hand(leap_like)
    rejections = Rejections()
    bridge = Ros2Bridge(Ros2BridgeConfig((HandOutput(str(leap_like), kind, period_ns=1_000_000),)), rejections)
    q = [float(v) + 0.001 * i for i, v in enumerate(hand.mid_range())]
    out = bridge.on_command(command(hand, q, 123_456_789, Stamper("mapper-allegro")))
    assert not rejections.counts
    by_name = dict(zip(hand.joint_names, q))
    expected = tuple(by_name[j] for j in (hand.joint_names[i] for i in hand.config.ros2.order))
    assert out.topic == "/handmap/allegro/joint_command"
    assert out.positions == expected
    if kind == "array":
        assert isinstance(out, ArrayOut)
    elif kind == "trajectory":
        assert isinstance(out, TrajectoryOut)
        assert out.names == tuple(LEAP_ORDER) and out.stamp_ns == 123_456_789 and out.time_from_start_ns == 1_000_000
    else:
        assert isinstance(out, JointStateOut)
        assert out.names == tuple(LEAP_ORDER) and out.stamp_ns == 123_456_789
        assert out.positions[LEAP_ORDER.index(LEAP_NAMES["thumb_rot"])] == by_name["thumb_rot"]


def test_topic_is_settable_and_checked() -> None:
    bridge = Ros2Bridge(Ros2BridgeConfig((HandOutput("allegro", topic="/allegro_hand/joint_cmd"),)), Rejections())
    assert bridge.command_topic("allegro") == "/allegro_hand/joint_cmd"
    for bad in ("relative/topic", "/a//b", "/9abc", "/a-b"):
        with pytest.raises(ParameterError, match="expected an absolute ROS 2 topic name"):
            HandOutput("allegro", topic=bad)
    with pytest.raises(ParameterError, match="expected one of joint_state, array, trajectory"):
        HandOutput("allegro", "position")
    with pytest.raises(ParameterError, match="given to more than one stream"):
        Ros2Bridge(Ros2BridgeConfig((HandOutput("allegro", topic="/x"),), ph_topic="/x"), Rejections())


def test_bad_commands_are_rejected_and_counted() -> None:
    hand = load_hand("allegro")
    rejections = Rejections()
    bridge = Ros2Bridge(Ros2BridgeConfig((HandOutput("allegro"),)), rejections)
    stamper = Stamper("mapper-allegro")
    good = hand.mid_range().tolist()
    nan = list(good)
    nan[3] = math.nan
    far = list(good)
    far[0] = hand.upper[0] + 0.1
    other = command(hand, good, 1, stamper)
    other.hand = "dlr_hit2"
    assert bridge.on_command(command(hand, good[:-1], 1, stamper)) is None
    assert bridge.on_command(command(hand, nan, 1, stamper)) is None
    assert bridge.on_command(command(hand, far, 1, stamper)) is None
    assert bridge.on_command(other) is None
    assert dict(rejections.counts) == {"joint_count": 1, "nonfinite": 1, "out_of_limits": 1, "unknown_hand": 1}
    newer = command(hand, good, 1, stamper)
    assert bridge.on_command(newer) is not None
    older = command(hand, good, 1, Stamper("mapper-allegro"))
    older.header.seq = newer.header.seq - 1
    assert bridge.on_command(older) is None
    assert rejections.counts["sequence"] == 1
    assert bridge.published == {"allegro": 1}


def test_ph_frame_becomes_a_joint_state_stamped_with_its_capture() -> None:
    rejections = Rejections()
    bridge = Ros2Bridge(Ros2BridgeConfig((HandOutput("allegro"),)), rejections)
    primary = load_hand("paradigmatic")
    frame = HandJoints(hand="paradigmatic", positions=primary.mid_range().tolist())
    Stamper("source").stamp(frame)
    out = bridge.on_ph_frame(frame)
    assert out.topic == "/handmap/ph/joint_states" and out.names == primary.joint_names
    assert out.stamp_ns == frame.header.stamp_ns and out.positions == tuple(primary.mid_range().tolist())
    fitted = HandJoints(hand="paradigmatic", positions=primary.mid_range().tolist())
    fitted.lineage.source_stamp_ns = time.time_ns() - 5_000_000  # the keypoints' capture, before the fit
    Stamper("source2").stamp(fitted)
    assert bridge.on_ph_frame(fitted).stamp_ns == fitted.lineage.source_stamp_ns
    wrong = HandJoints(hand="paradigmatic", positions=[0.0] * 3)
    Stamper("source3").stamp(wrong)
    assert bridge.on_ph_frame(wrong) is None and rejections.counts["joint_count"] == 1


def test_transforms_keep_frame_ids_stamps_and_numbers() -> None:
    rejections = Rejections()
    bridge = Ros2Bridge(Ros2BridgeConfig((HandOutput("allegro"),)), rejections)
    msg = FrameTransforms()
    t = msg.transforms.add(parent_frame_id="allegro", child_frame_id="allegro/index_tip")
    t.timestamp.seconds, t.timestamp.nanos = 12, 345
    t.translation.x, t.translation.y, t.translation.z = 0.01, 0.02, 0.03
    t.rotation.w = 1.0
    out = bridge.on_transforms(msg)
    assert out.topic == "/tf"
    (tf,) = out.transforms
    assert (tf.parent, tf.child, tf.stamp_ns) == ("allegro", "allegro/index_tip", 12_000_000_345)
    assert tf.translation == (0.01, 0.02, 0.03) and tf.rotation == (0.0, 0.0, 0.0, 1.0)
    t.translation.x = math.inf
    assert bridge.on_transforms(msg) is None and rejections.counts["nonfinite"] == 1


def test_descriptions_are_the_urdfs() -> None:
    bridge = Ros2Bridge(Ros2BridgeConfig((HandOutput("allegro"),)), Rejections())
    (desc,) = bridge.descriptions()
    assert desc.topic == "/handmap/allegro/robot_description"
    assert desc.urdf == (builtin_hands_dir() / "allegro" / "hand.urdf").read_text()
    assert Ros2Bridge(Ros2BridgeConfig((HandOutput("allegro"),), descriptions=False), Rejections()).descriptions() == []
