"""The ros2 service's logic: decoded handmap messages turned into plain records of what to publish on ROS 2.

No rclpy here (and no Zenoh): the service (services/ros2/) turns each record into its ROS message, so this runs
and is tested in process without ROS installed. Per target hand, a command becomes one of

- `sensor_msgs/JointState` (`JointStateOut`), the default: what LEAP's, Allegro's and Shadow's drivers take;
- `std_msgs/Float64MultiArray` (`ArrayOut`), for a ros2_control `forward_command_controller`;
- `trajectory_msgs/JointTrajectory` with one point (`TrajectoryOut`), for a `joint_trajectory_controller`,

named and ordered as the hand's `[ros2]` table says (hand.toml; by default the URDF's names in canonical order)
and stamped with the capture time of the PH frame it maps (the command's lineage `source_stamp_ns`), so that a
ROS subscriber measures end to end from its own clock. The PH's joints become a JointState too, the link poses of
the recording (`foxglove.FrameTransforms`) `/tf` transforms, and each hand's URDF a latched `robot_description`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from shared.core.errors import MessageError, ParameterError
from shared.models.hands import HandKinematics, load_hand
from shared.nodes.base import Rejections
from shared.wire.messages import HandJoints, JointCommand
from shared.wire.messages.checks import CommandCheck, FrameCheck

COMMAND_TYPES = ("joint_state", "array", "trajectory")
DEFAULT_COMMAND_TYPE = "joint_state"
PH_JOINT_STATES_TOPIC = "/handmap/ph/joint_states"
TF_TOPIC = "/tf"


def default_command_topic(hand: str) -> str:
    return f"/handmap/{hand}/joint_command"


def description_topic(hand: str) -> str:
    return f"/handmap/{hand}/robot_description"


@dataclass(frozen=True)
class JointStateOut:
    """A `sensor_msgs/JointState`: `header.stamp` = `stamp_ns` [ns], names and positions [rad] in the same order."""

    topic: str
    stamp_ns: int
    names: tuple[str, ...]
    positions: tuple[float, ...]


@dataclass(frozen=True)
class ArrayOut:
    """A `std_msgs/Float64MultiArray` of joint positions [rad] in the hand's ROS joint order (no layout: a
    forward_command_controller reads the data alone)."""

    topic: str
    positions: tuple[float, ...]


@dataclass(frozen=True)
class TrajectoryOut:
    """A `trajectory_msgs/JointTrajectory` of one point: reach `positions` [rad] `time_from_start_ns` [ns] after
    `stamp_ns` [ns] (one command period: the next command replaces it by then)."""

    topic: str
    stamp_ns: int
    names: tuple[str, ...]
    positions: tuple[float, ...]
    time_from_start_ns: int


@dataclass(frozen=True)
class Transform:
    """One `geometry_msgs/TransformStamped`: `child` in `parent`'s frame, [ns], [m], quaternion x y z w."""

    stamp_ns: int
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


@dataclass(frozen=True)
class TransformsOut:
    """A `tf2_msgs/TFMessage`."""

    topic: str
    transforms: tuple[Transform, ...]


@dataclass(frozen=True)
class DescriptionOut:
    """A `std_msgs/String` holding a hand's URDF, published once with transient-local durability."""

    topic: str
    urdf: str


CommandOut = JointStateOut | ArrayOut | TrajectoryOut


@dataclass(frozen=True)
class HandOutput:
    """What one target hand's commands become: `command_type` one of COMMAND_TYPES, on `topic` (None: the
    default `/handmap/<hand>/joint_command`), `period_ns` [ns] the command period (a trajectory point's
    time_from_start)."""

    hand: str  # a name or a hand folder, as `--hand`
    command_type: str = DEFAULT_COMMAND_TYPE
    topic: str | None = None
    period_ns: int = 2_000_000

    def __post_init__(self) -> None:
        if self.command_type not in COMMAND_TYPES:
            raise ParameterError(
                f"command type {self.command_type!r} for {self.hand}: expected one of {', '.join(COMMAND_TYPES)}"
            )
        if self.topic is not None:
            check_topic(self.topic, f"topic for {self.hand}")
        if self.period_ns <= 0:
            raise ParameterError(f"command period for {self.hand}: {self.period_ns} ns, expected > 0")


@dataclass(frozen=True)
class Ros2BridgeConfig:
    hands: tuple[HandOutput, ...]
    primary: str = "paradigmatic"
    ph_topic: str | None = PH_JOINT_STATES_TOPIC  # None: the PH's joints are not published
    descriptions: bool = True  # each hand's URDF on /handmap/<hand>/robot_description

    def __post_init__(self) -> None:
        if self.ph_topic is not None:
            check_topic(self.ph_topic, "PH joint-state topic")


def check_topic(topic: str, what: str) -> str:
    """A ROS 2 topic name as the bridge accepts it: absolute, chunks of letters, digits and '_' between '/'
    (ROS's own rule, checked here so that a bad option fails before any ROS node starts)."""
    chunks = topic.split("/")
    ok = topic.startswith("/") and all(c and (c[0].isalpha() or c[0] == "_") for c in chunks[1:])
    ok = ok and all(ch.isalnum() or ch == "_" for c in chunks[1:] for ch in c) and "__" not in topic
    if not ok:
        raise ParameterError(
            f"{what} {topic!r}: expected an absolute ROS 2 topic name, e.g. /robot/joint_command (chunks start with "
            "a letter or '_', then letters, digits and '_')"
        )
    return topic


@dataclass
class _Hand:
    kin: HandKinematics
    output: HandOutput
    topic: str
    names: tuple[str, ...]  # ROS names in message order
    order: tuple[int, ...]  # index into the command's positions, per message position
    check: CommandCheck


class Ros2Bridge:
    """Checks each handmap message and returns the ROS 2 record to publish for it; what fails a check is
    rejected (counted by reason) and produces nothing. Thread-safe as far as the service needs: each hand's
    commands and the PH frames arrive on one thread each and touch only their own state."""

    def __init__(self, config: Ros2BridgeConfig, rejections: Rejections):
        self.config, self.rejections = config, rejections
        self.hands: dict[str, _Hand] = {}
        for output in config.hands:
            kin = load_hand(output.hand)
            if kin.config.role != "target":
                raise ParameterError(f"--hand {output.hand}: not a target hand")
            if kin.name in self.hands:
                raise ParameterError(f"--hand {output.hand}: {kin.name!r} is given twice")
            ros2 = kin.config.ros2
            self.hands[kin.name] = _Hand(
                kin,
                output,
                output.topic or default_command_topic(kin.name),
                ros2.names,
                ros2.order,
                CommandCheck(kin),
            )
        topics = [h.topic for h in self.hands.values()] + [config.ph_topic]
        twice = sorted({t for t in topics if t is not None and topics.count(t) > 1})
        if twice:
            raise ParameterError(f"ROS topics {twice} are given to more than one stream")
        self.primary = load_hand(config.primary)
        self.ph_check = FrameCheck(self.primary)
        self.ph_names = self.primary.config.ros2.names
        self.ph_order = self.primary.config.ros2.order
        self.published = {name: 0 for name in self.hands}  # commands turned into records, per hand

    def command_topic(self, hand: str) -> str:
        return self.hands[hand].topic

    def descriptions(self) -> list[DescriptionOut]:
        """Each hand's URDF text, for its latched robot_description topic (none if turned off)."""
        if not self.config.descriptions:
            return []
        return [DescriptionOut(description_topic(n), h.kin.config.urdf.read_text()) for n, h in self.hands.items()]

    def on_command(self, command: JointCommand) -> CommandOut | None:
        """The ROS record of one `JointCommand`, or None if it is rejected (an unknown hand, a wrong joint count,
        a value not finite or outside the hand's limits, a sequence number going back)."""
        try:
            hand = self._hand_of(command)
            values = hand.check.check(command)
        except MessageError as exc:
            self.rejections.reject(exc, "command")
            return None
        stamp_ns = command.lineage.source_stamp_ns or command.header.stamp_ns
        positions = tuple(values[i] for i in hand.order)
        self.published[hand.kin.name] += 1
        kind = hand.output.command_type
        if kind == "array":
            return ArrayOut(hand.topic, positions)
        if kind == "trajectory":
            return TrajectoryOut(hand.topic, stamp_ns, hand.names, positions, hand.output.period_ns)
        return JointStateOut(hand.topic, stamp_ns, hand.names, positions)

    def _hand_of(self, command: JointCommand) -> _Hand:
        hand = self.hands.get(command.hand)
        if hand is None:
            raise MessageError("unknown_hand", f"command for {command.hand!r}; this bridge serves {list(self.hands)}")
        return hand

    def on_ph_frame(self, frame: HandJoints) -> JointStateOut | None:
        """The PH's joints as a JointState stamped with the frame's capture time, or None (rejected, or the PH's
        topic turned off)."""
        if self.config.ph_topic is None:
            return None
        try:
            q = self.ph_check.check(frame)
        except MessageError as exc:
            self.rejections.reject(exc, "ph frame")
            return None
        values = q.tolist()
        stamp_ns = frame.lineage.source_stamp_ns or frame.header.stamp_ns
        return JointStateOut(self.config.ph_topic, stamp_ns, self.ph_names, tuple(values[i] for i in self.ph_order))

    def on_transforms(self, message: FrameTransforms) -> TransformsOut | None:
        """A hand's TF tree (the sim's `th/<hand>/tf`, the source's `ph/tf`) as /tf transforms, frame ids kept
        (`<hand>/<link>`, `ph/<link>`), or None: a tree with a transform not finite or without its frame ids is
        rejected whole."""
        try:
            return self._transforms(message)
        except MessageError as exc:
            self.rejections.reject(exc, "transforms")
            return None

    @staticmethod
    def _transforms(message: FrameTransforms) -> TransformsOut:
        transforms = []
        for t in message.transforms:
            p, q = t.translation, t.rotation
            numbers = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
            if not all(math.isfinite(v) for v in numbers):
                raise MessageError("nonfinite", f"transform {t.parent_frame_id} → {t.child_frame_id} is not finite")
            if not t.parent_frame_id or not t.child_frame_id:
                raise MessageError("frame_id", "a transform without its parent or child frame id")
            stamp_ns = t.timestamp.seconds * 1_000_000_000 + t.timestamp.nanos
            transforms.append(
                Transform(stamp_ns, t.parent_frame_id, t.child_frame_id, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
            )
        return TransformsOut(TF_TOPIC, tuple(transforms))

    def counters(self) -> Mapping[str, int]:
        return {f"commands_{name}": n for name, n in self.published.items()}
