"""The ros2 service in a real graph: a ROS 2 subscriber in another process receives every command the service
took, each equal to the recording's, for each of the three command types, named as each hand's [ros2] table says."""

from __future__ import annotations

import ast
import os
import shutil
import sys
from pathlib import Path

import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from services.ros2.tf2_type import build
from shared.models.hands import builtin_hands_dir, load_hand
from shared.wire.messages import JointCommand
from shared.wire.recording.reader import iter_recorded
from tests.support import GIVE_UP_S, ROOT, JsonLinesProcess, graph_settings, handmap
from tests.test_ros2_bridge import LEAP_NAMES, LEAP_ORDER, ros2_table

pytestmark = pytest.mark.graph


def ros_environment(test_number: int) -> dict[str, str]:
    """A ROS 2 domain of the test's own (1..100, from the pid and the test), discovery on this host only."""
    return {
        "ROS_DOMAIN_ID": str(1 + (os.getpid() * 7 + test_number) % 100),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }


class Listener(JsonLinesProcess):
    """tests/ros2_listener.py in a subprocess: what it received, a JSON line a message."""

    def __init__(self, specs: list[str], env: dict[str, str]):
        super().__init__("ros2_listener.py", specs, env)

    def stop(self) -> int:
        return self.terminate()


def recorded_commands(mcap: Path, hand: str) -> list[JointCommand]:
    """The hand's commands in the recording, in the order they were sent (their sequence numbers)."""
    commands = [JointCommand.FromString(r.data) for r in iter_recorded(mcap) if r.topic.endswith(f"/th/{hand}/command")]
    return sorted(commands, key=lambda c: c.header.seq)


@pytest.fixture
def leap_like(tmp_path: Path) -> Path:
    """Allegro as a LEAP driver names it (joints "0".."15", index first), under a name of its own."""
    dst = tmp_path / "leap_like"
    shutil.copytree(builtin_hands_dir() / "allegro", dst)
    toml = dst / "hand.toml"
    toml.write_text(
        toml.read_text().replace('name = "allegro"', 'name = "leap_like"') + ros2_table(LEAP_NAMES, LEAP_ORDER)
    )
    return dst


def test_every_command_reaches_ros_as_recorded_for_each_type(tmp_path: Path, leap_like: Path) -> None:
    hands = {"leap_like": "joint_state", "dlr_hit2": "array", "three_finger": "trajectory"}
    topics = {h: f"/handmap/{h}/joint_command" for h in hands}
    topics["dlr_hit2"] = "/dlr_hit2/forward_position_controller/commands"
    rate = 100.0
    env = {**os.environ, **ros_environment(0), **graph_settings("ros2"), "PYTHONPATH": str(ROOT)}
    listener = Listener(
        [f"{kind}:{topics[h]}" for h, kind in hands.items()] + ["string:/handmap/leap_like/robot_description"], env
    )
    out = tmp_path / "run"
    try:
        result = handmap(
            "run",
            "--hand", str(leap_like), "--hand", "dlr_hit2", "--hand", "three_finger",
            "--mode", "joint", "--rate", str(rate), "--seconds", "2", "--out", str(out),
            "--ros2", "--ros2-wait", str(GIVE_UP_S),
            "--ros2-command-type", "dlr_hit2=array", "--ros2-command-type", "three_finger=trajectory",
            "--ros2-topic", f"dlr_hit2={topics['dlr_hit2']}",
            env=env,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr[-3000:]
        log = (out / "services.log").read_text()
        (summary,) = [line for line in log.splitlines() if "handmap.ros2: published" in line]
        assert summary.endswith("rejected none"), summary
        # The command's last hop holds the CPUs' wakeup latency as the mapper does (said, whatever the permission).
        configs = [line for line in log.splitlines() if "handmap.ros2: config " in line]  # (its warm standby too)
        assert configs and all('"cpu_latency": ' in line for line in configs), configs
        # What the service took from Zenoh: the mappers publish commands latest-value (a robot wants the newest, and
        # a late one is superseded rather than queued), so on a starved machine it can get fewer than were recorded
        # (the recorder's come in reliable batches). Every one it took must reach ROS, once, in order, exact.
        forwarded = ast.literal_eval(summary.split("published ", 1)[1].split(" commands", 1)[0])
        received = {}
        for hand in hands:
            recorded = recorded_commands(out / "session.mcap", hand)
            assert recorded and 0 < forwarded[hand] <= len(recorded), (hand, forwarded, len(recorded))
            received[hand] = listener.wait_count(topics[hand], forwarded[hand])
            assert len(received[hand]) == forwarded[hand], hand  # every command it forwarded, none twice
            kin = load_hand(leap_like if hand == "leap_like" else hand)
            sent = iter(recorded)
            for got in received[hand]:
                # The recorded command it is: the next one in the recording with its values (and stamp).
                match = next(
                    (
                        c
                        for c in sent
                        if got["positions"] == [c.positions[i] for i in kin.config.ros2.order]
                        and got.get("stamp_ns", c.lineage.source_stamp_ns) == c.lineage.source_stamp_ns
                    ),
                    None,
                )
                assert match is not None, (hand, got)
                if hands[hand] != "array":
                    assert got["names"] == list(kin.config.ros2.names)
                if hands[hand] == "trajectory":
                    assert got["time_from_start_ns"] == round(1e9 / rate)
            if forwarded[hand] < len(recorded):
                print(f"{hand}: {len(recorded) - forwarded[hand]} of {len(recorded)} superseded before the service")
        assert received["leap_like"][0]["names"] == LEAP_ORDER
        (description,) = listener.messages("/handmap/leap_like/robot_description")
        assert description["data"] == (leap_like / "hand.urdf").read_text()
    finally:
        assert listener.stop() == 0, listener.popen.stderr.read()[-2000:]


def test_link_transforms_reach_ros_as_tf_messages(tmp_path: Path) -> None:
    """/tf as tf2_msgs/TFMessage without a tf2_msgs package: a ROS subscriber of the type (rclpy decoding it with
    the type support services/ros2/tf2_type.py builds) receives the PH's and the hand's links as recorded. The
    build (10-30 s, once per cache) is made first: the service publishes /tf only once it has it."""
    build(Path(sys.prefix))
    env = {**os.environ, **ros_environment(1), **graph_settings("ros2tf"), "PYTHONPATH": str(ROOT)}
    listener = Listener(["joint_state:/handmap/allegro/joint_command", "tf:/tf"], env)
    out = tmp_path / "run"
    try:
        result = handmap(
            "run", "--hand", "allegro", "--mode", "joint", "--rate", "100", "--seconds", "2", "--out", str(out),
            "--ros2", "--ros2-wait", str(GIVE_UP_S), env=env,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr[-3000:]
        recorded = {}
        for r in iter_recorded(out / "session.mcap"):
            if r.topic.endswith("/tf"):
                for t in FrameTransforms.FromString(r.data).transforms:
                    stamp = t.timestamp.seconds * 1_000_000_000 + t.timestamp.nanos
                    recorded[(t.child_frame_id, stamp)] = [t.translation.x, t.translation.y, t.translation.z]
        log = (out / "services.log").read_text()
        (summary,) = [line for line in log.splitlines() if "handmap.ros2: published" in line]
        published = int(summary.split(" PH joint states, ")[1].split(" TF messages")[0])
        assert published > 0, summary
        messages = listener.wait_count("/tf", published)
        assert messages and "/tf is not published" not in log
        matched = {"ph": 0, "allegro": 0}
        for message in messages:
            for t in message["transforms"]:
                key = (t["child"], t["stamp_ns"])
                if key in recorded:
                    assert t["translation"] == recorded[key], key
                    matched[t["child"].split("/")[0]] += 1
        assert matched["ph"] > 0 and matched["allegro"] > 0, matched
    finally:
        assert listener.stop() == 0, listener.popen.stderr.read()[-2000:]
