"""`handmap sessions export SESSION --ros2 OUT`: a recorded session as a ROS 2 bag, read back with rosbags (every
message, value and stamp as recorded) and decoded with rclpy's own deserializer (what ROS tools will read).

rclpy's CDR writer pads differently from rosbags', so decoded messages are compared, never bytes. No `tf2_msgs`
Python package exists beside the venv's rclpy wheels: the TF is decoded with rosbags only."""

from __future__ import annotations

import json
import sys
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from rclpy.validate_full_topic_name import validate_full_topic_name
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from shared.apps.cli.main import main
from shared.models.hands import load_hand
from shared.nodes.recorder import RecorderNode
from shared.wire.messages import HandJoints, HandState, JointCommand, Stamper
from shared.wire.recording.reader import decode_recorded, iter_recorded, session_info
from shared.wire.recording.ros2_bag import TYPESTORE, bag_topic, export_ros2_bag
from shared.wire.transport.keys import Keys
from shared.wire.transport.ros2_topics import ros_name_token

EXAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "example"
T0 = 1_800_000_000_000_000_000  # [ns]
# The example's streams and the bag topics they go to (written out here, not derived from the code under test).
EXAMPLE_TOPICS = {
    "handmap/run/ph/joints": "/handmap/ph/joint_states",
    "handmap/run/ph/tf": "/tf",
    "handmap/run/th/allegro/command": "/handmap/allegro/joint_command",
    "handmap/run/th/allegro/state": "/handmap/allegro/joint_states",
    "handmap/run/th/allegro/tf": "/tf",
}


def _read_bag(path: Path) -> dict[str, list[tuple[int, bytes, object]]]:
    """Per bag topic: (log time [ns], raw CDR, rosbags' decoded message), in the bag's order."""
    out: dict[str, list] = defaultdict(list)
    with AnyReader([path], default_typestore=TYPESTORE) as reader:
        for connection, log_ns, raw in reader.messages():
            out[connection.topic].append((log_ns, bytes(raw), reader.deserialize(raw, connection.msgtype)))
    return out


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


@pytest.fixture(scope="module")
def example_bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("bag") / "example"
    export_ros2_bag(EXAMPLE / "session.mcap", out)
    return out


def test_every_exported_stream_has_the_recordings_message_count(example_bag: Path) -> None:
    info = session_info(EXAMPLE / "session.mcap")
    expected: Counter[str] = Counter()
    for key, topic in EXAMPLE_TOPICS.items():
        expected[topic] += info.channels[key]["messages"]
    bag = _read_bag(example_bag)
    assert {topic: len(messages) for topic, messages in bag.items()} == dict(expected)
    assert all(n > 0 for n in expected.values())
    for topic in bag:
        validate_full_topic_name(topic)  # raises on a name ROS refuses


def test_values_stamps_and_log_times_are_the_recordings(example_bag: Path) -> None:
    bag = _read_bag(example_bag)
    names = {hand: list(load_hand(hand).joint_names) for hand in ("paradigmatic", "allegro")}
    streams: dict[str, list[str]] = defaultdict(list)  # bag topic -> the recording's streams on it (/tf: PH, TH)
    for key, topic in EXAMPLE_TOPICS.items():
        streams[topic].append(key)
    for topic, keys in streams.items():
        recorded = list(iter_recorded(EXAMPLE / "session.mcap", topics=keys))
        exported = bag[topic]
        assert len(recorded) == len(exported), topic
        for record, (log_ns, _, ros) in zip(recorded, exported, strict=True):
            message = decode_recorded(record)
            assert log_ns == record.log_time_ns, topic
            if topic == "/tf":
                assert len(ros.transforms) == len(message.transforms) > 0
                for t, r in zip(message.transforms, ros.transforms, strict=True):
                    assert _stamp_ns(r.header) == t.timestamp.seconds * 1_000_000_000 + t.timestamp.nanos
                    assert (r.header.frame_id, r.child_frame_id) == (t.parent_frame_id, t.child_frame_id)
                    v, q = r.transform.translation, r.transform.rotation
                    assert (v.x, v.y, v.z) == (t.translation.x, t.translation.y, t.translation.z)
                    assert (q.x, q.y, q.z, q.w) == (t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w)
                continue
            assert _stamp_ns(ros.header) == message.header.stamp_ns == record.publish_time_ns, topic
            assert ros.position.tolist() == list(message.positions), topic
            assert list(ros.name) == names[message.hand], topic
            assert len(ros.velocity) == len(ros.effort) == 0  # handmap's joint messages carry positions only


def test_every_joint_state_decodes_with_rclpy_as_with_rosbags(example_bag: Path) -> None:
    bag = _read_bag(example_bag)
    checked = 0
    for topic, messages in bag.items():
        if topic == "/tf":  # no tf2_msgs for rclpy here: rosbags decoded these above
            continue
        for _, raw, ros in messages:
            decoded = deserialize_message(raw, JointState)
            assert (decoded.header.stamp.sec, decoded.header.stamp.nanosec) == (
                ros.header.stamp.sec,
                ros.header.stamp.nanosec,
            )
            assert decoded.header.frame_id == ros.header.frame_id
            assert list(decoded.name) == list(ros.name)
            assert np.array_equal(np.asarray(decoded.position), ros.position)
            assert len(decoded.velocity) == len(decoded.effort) == 0
            checked += 1
    assert checked == sum(len(m) for t, m in bag.items() if t != "/tf") > 0


def _record(tmp_path: Path, hand: str, with_names: bool, metadata: dict | None = None) -> Path:
    """A small recording made by the recorder node in process: PH frames, commands and states of `hand` (allegro's
    vectors), and the PH's link transforms."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

    keys = Keys("t")
    node = RecorderNode(keys, tmp_path, 0.05, metadata or {})
    ph, allegro = load_hand("paradigmatic"), load_hand("allegro")
    stamper = Stamper("test")
    for i in range(3):
        t = T0 + i * 1_000_000
        names = list(ph.joint_names) if with_names else []
        frame = HandJoints(hand=ph.name, joint_names=names, positions=(ph.neutral() + i).tolist())
        for key, msg in (
            (keys.ph_joints, frame),
            (keys.command(hand), JointCommand(hand=hand, positions=allegro.neutral().tolist())),
            (keys.state(hand), HandState(hand=hand, positions=allegro.neutral().tolist())),
        ):
            stamper.stamp(msg, t)
            node.on_message(key, msg.SerializeToString(), t + 1000)
        tf = FrameTransforms()
        link = tf.transforms.add(parent_frame_id="ph", child_frame_id="ph/index_tip")
        link.timestamp.FromNanoseconds(t)
        link.translation.x, link.rotation.w = 0.1 * i, 1.0
        node.on_message(keys.ph_tf, tf.SerializeToString(), t + 2000)
    node.close()
    return tmp_path / "session.mcap"


def test_ph_transforms_go_to_tf_and_a_hand_name_becomes_a_ros_token(tmp_path: Path) -> None:
    """A hand handmap cannot load (given by a path on another machine, say) named with characters ROS refuses:
    its topics are renamed, its messages go without names and are counted; the PH frames' own names are used."""
    recording = _record(tmp_path / "rec", "my-hand.v2", with_names=True)
    out = export_ros2_bag(recording, tmp_path / "bag")
    assert out.topics == {
        "/handmap/ph/joint_states": 3,
        "/handmap/my_hand_v2/joint_command": 3,
        "/handmap/my_hand_v2/joint_states": 3,
        "/tf": 3,
    }
    assert out.unnamed == {"/handmap/my_hand_v2/joint_command": 3, "/handmap/my_hand_v2/joint_states": 3}
    bag = _read_bag(tmp_path / "bag")
    tf = [ros.transforms[0] for _, _, ros in bag["/tf"]]
    assert [t.transform.translation.x for t in tf] == [0.0, 0.1, 0.2]
    assert [_stamp_ns(t.header) for t in tf] == [T0, T0 + 1_000_000, T0 + 2_000_000]
    assert [log_ns for log_ns, _, _ in bag["/tf"]] == [T0 + 2000, T0 + 1_002_000, T0 + 2_002_000]
    assert list(bag["/handmap/ph/joint_states"][0][2].name) == list(load_hand("paradigmatic").joint_names)
    assert ros_name_token("9fingers") == "hand_9fingers" and ros_name_token("a__b") == "a_b"
    # Each side's PH joints on their own topic, as the live bridge publishes them; both sides' trees on /tf.
    assert bag_topic("handmap/s/ph/joints") == "/handmap/ph/joint_states"
    assert bag_topic("handmap/s/ph/left/joints") == "/handmap/ph_left/joint_states"
    assert bag_topic("handmap/s/ph/left/tf") == bag_topic("handmap/s/ph/tf") == "/tf"


def test_a_recordings_joint_names_record_names_the_hand(tmp_path: Path) -> None:
    """PH frames without names take the PH's record (the recorder writes it from the model); a hand this machine
    cannot load takes the record the recording carries for it."""
    names = [f"j{i}" for i in range(len(load_hand("allegro").joint_names))]
    record = {"hand": "my-hand.v2", "joint_names": json.dumps(names)}
    recording = _record(tmp_path / "rec", "my-hand.v2", with_names=False, metadata={"joint_names/my-hand.v2": record})
    out = export_ros2_bag(recording, tmp_path / "bag")
    assert out.unnamed == {}
    bag = _read_bag(tmp_path / "bag")
    assert [list(ros.name) for _, _, ros in bag["/handmap/my_hand_v2/joint_states"]] == [names] * 3
    ph_names = list(load_hand("paradigmatic").joint_names)
    assert [list(ros.name) for _, _, ros in bag["/handmap/ph/joint_states"]] == [ph_names] * 3


def test_the_cli_writes_the_bag_and_refuses_bad_arguments(tmp_path: Path, capsys, monkeypatch) -> None:
    out = tmp_path / "bag"
    assert main(["sessions", "export", str(EXAMPLE), "--ros2", str(out), "--json"]) == 0
    written = json.loads(capsys.readouterr().out)
    assert written["messages"] == sum(written["topics"].values()) > 0 and (out / "metadata.yaml").is_file()

    assert main(["sessions", "export", str(EXAMPLE), "--ros2", str(out)]) == 2
    assert "exists already" in capsys.readouterr().err
    assert main(["sessions", "export", str(tmp_path), "--ros2", str(tmp_path / "other")]) == 2
    assert "no session.mcap" in capsys.readouterr().err
    garbage = tmp_path / "garbage" / "session.mcap"
    garbage.parent.mkdir()
    garbage.write_text("not an mcap\n")
    assert main(["sessions", "export", str(garbage.parent), "--ros2", str(tmp_path / "other")]) == 2
    assert "not an MCAP file" in capsys.readouterr().err and not (tmp_path / "other").exists()

    # Without the ros2 extra: the module that needs rosbags cannot be imported, and the command says what to install.
    monkeypatch.delitem(sys.modules, "shared.wire.recording.ros2_bag")
    monkeypatch.setitem(sys.modules, "rosbags.rosbag2", None)
    assert main(["sessions", "export", str(EXAMPLE), "--ros2", str(tmp_path / "other")]) == 2
    assert 'pip install -e ".[ros2]"' in capsys.readouterr().err
