"""The ros2 service's logic: decoded handmap messages turned into plain records of what to publish on ROS 2.

No rclpy here (and no Zenoh): `Ros2Node` is the service's node on the one protocol (`step`), its ROS side on
streams of their own (`ros_stream`: `ros2/<topic>`), and the service (services/ros2/) turns each record into its ROS
message, so this runs and is tested in process, in lock-step too, without ROS installed.
Per target hand, a command becomes one of

- `sensor_msgs/JointState` (`JointStateOut`), the default: what LEAP's, Allegro's and Shadow's drivers take;
- `std_msgs/Float64MultiArray` (`ArrayOut`), for a ros2_control `forward_command_controller`;
- `trajectory_msgs/JointTrajectory` with one point (`TrajectoryOut`), for a `joint_trajectory_controller`,

named and ordered as the hand's `[ros2]` table says (hand.toml; by default the URDF's names in canonical order)
and stamped with the capture time of the PH frame it maps (the command's lineage `source_stamp_ns`), so that a
ROS subscriber measures end to end from its own clock. The PH's joints become a JointState too, each side's on its
own topic named with the side as the PH's name is (`/handmap/ph/joint_states`, `/handmap/ph_left/joint_states`:
`side_topic`), the link poses of the recording (`foxglove.FrameTransforms`) `/tf` transforms, and each hand's URDF a
latched `robot_description`.
"""

from __future__ import annotations

import functools
import logging
import math
import operator
from collections import defaultdict
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from shared.core.errors import MessageError, ParameterError
from shared.core.sides import check_side
from shared.models.hands import HandKinematics, load_hand
from shared.models.hands.registry import load_config, primary_for_side
from shared.nodes.base import Envelope, Rejections
from shared.nodes.ros2_inputs import JointStateIn, PhJointsInput, RobotStateNode
from shared.wire.messages import HandJoints, JointCommand, M, decode
from shared.wire.messages.checks import CommandCheck, FrameCheck
from shared.wire.transport.keys import PH_JOINTS, ph, ph_side, th
from shared.wire.transport.ros2_topics import PH_JOINT_STATES_TOPIC, side_topic

COMMAND_TYPES = ("joint_state", "array", "trajectory")
DEFAULT_COMMAND_TYPE = "joint_state"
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
    """What the ros2 service publishes on ROS 2, and (`robots`, `input_topic`) what it takes in from there."""

    hands: tuple[HandOutput, ...]
    primary: str = "paradigmatic"
    ph_topic: str | None = PH_JOINT_STATES_TOPIC  # None: the PH's joints are not published
    descriptions: bool = True  # each hand's URDF on /handmap/<hand>/robot_description
    tf: bool = True  # the PH's and the hands' link poses on /tf
    robots: tuple[tuple[str, str], ...] = ()  # (hand name, topic): a robot's measured joints as th/<hand>/state
    robot_stale_after_ns: int = 250_000_000  # [ns] no robot state for this long flags the robot stale
    input_topic: str | None = None  # a glove's or tracker's PH joints as ph/joints
    sides: tuple[str, ...] = ("right",)  # the graph's PH sides (HANDMAP_SIDES): each one's frames and TF taken

    def __post_init__(self) -> None:
        if self.ph_topic is not None:
            check_topic(self.ph_topic, "PH joint-state topic")
        if not self.sides or len(set(self.sides)) != len(self.sides):
            raise ParameterError(f"PH sides {self.sides}: expected right, left or both, each once")
        for side in self.sides:
            check_side(side)
        for hand, topic in self.robots:
            check_topic(topic, f"--robot-state topic for {hand}")
        if self.input_topic is not None:
            check_topic(self.input_topic, "--input-topic")
        if self.robot_stale_after_ns <= 0:
            raise ParameterError(f"robot stale timeout {self.robot_stale_after_ns} ns: expected > 0")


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

    def __post_init__(self) -> None:
        # The command's positions in message order, in one C call (a generator a command costs a Python frame a
        # joint); itemgetter of one index gives the value itself, not a tuple.
        if self.order == tuple(range(len(self.order))):
            self.pick: Callable[[Sequence[float]], tuple[float, ...]] = tuple
        elif len(self.order) == 1:
            (i,) = self.order
            self.pick = lambda values: (values[i],)
        else:
            self.pick = operator.itemgetter(*self.order)


class _Side:
    """One PH side's part of the bridge: its frames' check (its PH model), its ROS names and order, its topic."""

    def __init__(self, kin: HandKinematics, ph_topic: str | None):
        self.check = FrameCheck(kin)
        self.names: tuple[str, ...] = kin.config.ros2.names
        self.order: tuple[int, ...] = kin.config.ros2.order
        self.topic = None if ph_topic is None else side_topic(ph_topic, kin.config.side)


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
        self.primary = load_hand(config.primary)
        # Each side's PH (the primary hand of that side: `primary_for_side`), its frames checked against it.
        self.ph_sides = {side: _Side(primary_for_side(self.primary, side), config.ph_topic) for side in config.sides}
        topics = [h.topic for h in self.hands.values()] + [s.topic for s in self.ph_sides.values()]
        twice = sorted({t for t in topics if t is not None and topics.count(t) > 1})
        if twice:
            raise ParameterError(f"ROS topics {twice} are given to more than one stream")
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
        positions = hand.pick(values)
        self.published[hand.kin.name] += 1
        kind = hand.output.command_type
        if kind == "joint_state":
            return JointStateOut(hand.topic, stamp_ns, hand.names, positions)
        if kind == "array":
            return ArrayOut(hand.topic, positions)
        return TrajectoryOut(hand.topic, stamp_ns, hand.names, positions, hand.output.period_ns)

    def _hand_of(self, command: JointCommand) -> _Hand:
        hand = self.hands.get(command.hand)
        if hand is None:
            raise MessageError("unknown_hand", f"command for {command.hand!r}; this bridge serves {list(self.hands)}")
        return hand

    def on_ph_frame(
        self, frame: HandJoints, now_ns: int | None = None, side: str | None = None
    ) -> JointStateOut | None:
        """A PH's joints as a JointState on its side's topic, stamped with the frame's capture time, or None
        (rejected, or the PH's topic turned off). `side`: the side of the stream it came on (None: the frame's
        own); a side the bridge does not serve, or a frame of the other side than its stream's, is rejected as
        `wrong_side`. `now_ns` [ns]: the clock the frame's age is checked on (None: the wall clock)."""
        if self.config.ph_topic is None:
            return None
        own = frame.side or "right"  # (a recording from before two sides leaves it empty: the right)
        side = side or own
        served = self.ph_sides.get(side)
        if served is None or own != side:
            detail = (
                f"a {own} PH's frame on the {side} PH's stream"
                if own != side
                else f"a {side} PH's frame; this bridge serves {', '.join(self.ph_sides)}"
            )
            self.rejections.reject(MessageError("wrong_side", detail), "ph frame")
            return None
        try:
            q = served.check.check(frame, now_ns)
        except MessageError as exc:
            self.rejections.reject(exc, "ph frame")
            return None
        values = q.tolist()
        stamp_ns = frame.lineage.source_stamp_ns or frame.header.stamp_ns
        assert served.topic is not None  # (every side has its topic while the PH's topic is on)
        return JointStateOut(served.topic, stamp_ns, served.names, tuple(values[i] for i in served.order))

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


ROS_STREAMS = "ros2"  # the streams of the ROS 2 side: ros2<topic>, e.g. ros2/joint_states (`ros_stream`)
STALE_REPEAT_NS = 50_000_000  # [ns] a stale robot's last state is repeated this often


def ros_stream(topic: str) -> str:
    """The node's stream of a ROS 2 topic: what it publishes there (a record above) or takes from there (a
    `JointStateIn`), beside the session's streams."""
    return ROS_STREAMS + topic


def ros_topic(stream: str) -> str | None:
    """The ROS 2 topic of a `ros_stream`, else None (a stream of the session)."""
    return stream[len(ROS_STREAMS) :] if stream.startswith(ROS_STREAMS + "/") else None


RosRecord = JointStateOut | ArrayOut | TrajectoryOut | TransformsOut | DescriptionOut
RECORD_OF_TYPE: dict[str, type[CommandOut]] = {
    "joint_state": JointStateOut,
    "array": ArrayOut,
    "trajectory": TrajectoryOut,
}


class Ros2Node:
    """The ros2 service's node: the session's commands, PH frames and link transforms in, their ROS records out on
    `ros_stream`s; a robot's and a glove's JointStates (`JointStateIn` on their topics' `ros_stream`s) in, the
    robot's `th/<hand>/state` and the glove's `ph/joints` out. Its first step yields the hands' URDFs (latched on
    the ROS side); every step looks at the robots' states: one silent for the stale timeout has its last state
    repeated, flagged stale, every `STALE_REPEAT_NS` (a service steps with no input at least that often).

    Session messages arrive decoded (lock-step) or as their payloads' bytes (the service): what does not decode is
    rejected like any bad input."""

    def __init__(self, config: Ros2BridgeConfig, rejections: Rejections, log: logging.Logger | None = None):
        self.config = config
        self.rejections = rejections
        self.bridge = Ros2Bridge(config, rejections)
        log = log or logging.getLogger("handmap.ros2")
        self.robots: dict[str, RobotStateNode] = {}
        for name, topic in config.robots:
            hand = self.bridge.hands.get(load_config(name).name)
            if hand is None:
                raise ParameterError(
                    f"--robot-state {name}={topic}: {name} is not one of the hands {list(self.bridge.hands)}"
                )
            if hand.kin.name in self.robots:
                raise ParameterError(f"--robot-state: hand {hand.kin.name!r} is given twice")
            self.robots[hand.kin.name] = RobotStateNode(
                hand.output.hand, config.robot_stale_after_ns, topic, rejections, log
            )
        self._repeated_ns = dict.fromkeys(self.robots, 0)  # [ns] when each robot's stale state was last repeated
        self.glove = None if config.input_topic is None else PhJointsInput(config.primary, rejections)
        if config.input_topic is not None and config.input_topic in self.ros_publishers:
            raise ParameterError(f"--input-topic {config.input_topic}: the service publishes on it itself")
        self._takers: dict[str, list[Callable[[JointStateIn, int], Envelope | None]]] = defaultdict(list)
        for name, robot in self.robots.items():
            self._takers[robot.topic].append(functools.partial(self._robot_state, name, robot))
        if config.input_topic is not None:
            self._takers[config.input_topic].append(self._glove_frame)
        self._command_streams = frozenset(th(name, "command") for name in self.bridge.hands)
        streams = [th(name, "command") for name in self.bridge.hands]
        if config.ph_topic is not None:
            streams += [ph(side, "joints") for side in config.sides]
        if config.tf:
            streams += [*(ph(side, "tf") for side in config.sides), *(th(name, "tf") for name in self.bridge.hands)]
        self.subscribes = (*streams, *(ros_stream(topic) for topic in self._takers))
        self._started = False
        self.ph_joint_states = 0  # PH frames turned into JointStates, both sides
        self.ph_joint_states_by_side = dict.fromkeys(config.sides, 0)
        self.tf_messages = 0  # TF trees turned into TFMessages

    @property
    def ros_publishers(self) -> dict[str, type[RosRecord]]:
        """{ROS topic: the kind of record published there}, for the service's publishers made ahead of the first
        message (so that subscribers discover them before it is ready)."""
        out: dict[str, type[RosRecord]] = {
            h.topic: RECORD_OF_TYPE[h.output.command_type] for h in self.bridge.hands.values()
        }
        if self.config.descriptions:
            out.update({description_topic(name): DescriptionOut for name in self.bridge.hands})
        out.update({s.topic: JointStateOut for s in self.bridge.ph_sides.values() if s.topic is not None})
        if self.config.tf:
            out[TF_TOPIC] = TransformsOut
        return out

    @property
    def ros_subscriptions(self) -> tuple[str, ...]:
        """The ROS topics whose JointStates the node takes."""
        return tuple(self._takers)

    @property
    def publishes(self) -> tuple[str, ...]:
        """The session's streams the node publishes on."""
        return (*(th(name, "state") for name in self.robots), *((PH_JOINTS,) if self.glove is not None else ()))

    def counters(self) -> dict[str, int]:
        """The service's status counters of what the node made."""
        out = {f"ros_commands_{name}": n for name, n in self.bridge.published.items()}
        out["ros_ph_joint_states"], out["ros_tf_messages"] = self.ph_joint_states, self.tf_messages
        if "left" in self.ph_joint_states_by_side:  # (the right's alone as before: its count is the total)
            out["ros_ph_joint_states_left"] = self.ph_joint_states_by_side["left"]
        for name, robot in self.robots.items():
            out[f"robot_states_{name}"], out[f"robot_stale_states_{name}"] = robot.states, robot.stale_states
        if self.glove is not None:
            out["frames_published"] = self.glove.frames
        return out

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        if not self._started:
            self._started = True
            for description in self.bridge.descriptions():
                yield Envelope(ros_stream(description.topic), description)
        for envelope in inputs:
            if envelope.stream in self._command_streams:  # the most frequent input (up to 1 kHz a hand): first
                if (out := self._command(envelope.message, now_ns)) is not None:
                    yield out
            else:
                yield from self._take(envelope, now_ns)
        for name, robot in self.robots.items():
            if now_ns - self._repeated_ns[name] >= STALE_REPEAT_NS and (state := robot.tick(now_ns)) is not None:
                self._repeated_ns[name] = now_ns
                yield Envelope(th(name, "state"), state)

    def _take(self, envelope: Envelope, now_ns: int) -> Iterator[Envelope]:
        stream, message = envelope
        topic = ros_topic(stream)
        if topic is not None:  # each robot (or the glove) on the topic checks it: the others' joints are rejected
            for take in self._takers.get(topic, ()):
                if (out := take(message, now_ns)) is not None:
                    yield out
            return
        ph_stream = ph_side(stream)
        if ph_stream is not None and ph_stream[1] == "joints":
            side = ph_stream[0]
            frame = self._decoded(message, HandJoints, "ph frame")
            record: RosRecord | None = None if frame is None else self.bridge.on_ph_frame(frame, now_ns, side)
            self.ph_joint_states += record is not None
            if record is not None:
                self.ph_joint_states_by_side[side] += 1
        elif stream.endswith("/tf"):
            record = None
            tree = self._tree(message)
            if tree is not None and (record := self.bridge.on_transforms(tree)) is not None and not record.transforms:
                record = None
            self.tf_messages += record is not None
        else:  # th/<hand>/command of a hand the bridge does not serve: rejected as such
            if (out := self._command(message, now_ns)) is not None:
                yield out
            return
        if record is not None:
            yield Envelope(ros_stream(record.topic), record)

    def _command(self, message: Any, now_ns: int) -> Envelope | None:
        """A `th/<hand>/command`'s ROS record, or None (undecodable, or rejected by the bridge)."""
        command = self._decoded(message, JointCommand, "command")
        if command is None or (record := self.bridge.on_command(command)) is None:
            return None
        robot = self.robots.get(command.hand)
        if robot is not None:
            robot.on_command(command, now_ns)  # a command the robot is sent: its receipt goes with the next state
        return Envelope(ros_stream(record.topic), record)

    def _decoded(self, message: Any, kind: type[M], what: str) -> M | None:
        if not isinstance(message, bytes):
            return message
        try:
            return decode(message, kind)
        except MessageError as exc:
            self.rejections.reject(exc, what)
            return None

    def _tree(self, message: Any) -> FrameTransforms | None:
        if not isinstance(message, bytes):
            return message
        try:
            return FrameTransforms.FromString(message)
        except Exception as exc:  # protobuf's DecodeError, or bytes of another type
            self.rejections.reject(MessageError("undecodable", f"FrameTransforms does not parse ({exc})"), "transforms")
            return None

    def _robot_state(self, name: str, robot: RobotStateNode, msg: JointStateIn, now_ns: int) -> Envelope | None:
        state = robot.on_joint_state(msg, now_ns)
        if state is None:
            return None
        self._repeated_ns[name] = 0  # back: a later silence repeats at once
        return Envelope(th(name, "state"), state)

    def _glove_frame(self, msg: JointStateIn, _now_ns: int) -> Envelope | None:
        assert self.glove is not None  # (a taker only with a glove)
        frame = self.glove.on_joint_state(msg)
        return None if frame is None else Envelope(PH_JOINTS, frame)
