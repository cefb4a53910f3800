"""The ROS 2 side of the ros2 service: one rclpy node, its publishers, and each bridge record as its ROS message.

rclpy comes from wherever it is importable: the ROS 2 Kilted wheels of the `ros2` extra, or a sourced system
ROS 2. Nothing here depends on which.
"""

from __future__ import annotations

import functools
import logging
import threading
from collections.abc import Callable
from typing import Any

from services.ros2.tf2_type import tf_message_class
from shared.core.errors import HandmapError
from shared.nodes.ros2_bridge import (
    ArrayOut,
    DescriptionOut,
    JointStateOut,
    TrajectoryOut,
    TransformsOut,
)
from shared.nodes.ros2_inputs import JointStateIn
from shared.wire.messages.ros2_cdr import JointStateCdr

# [messages] a reliable publisher's history. Fast DDS's KEEP_LAST drops the oldest sample once the history is
# full, acknowledged or not: with 10, a subscriber whose receive thread stalled 10 ms at 1 kHz (a loaded host)
# lost commands. A second at 1 kHz rides out such stalls; a subscriber that wants only the latest keeps its own
# depth small.
QOS_DEPTH = 1000
STATE_DEPTH = 100  # [messages] a robot state subscription's history (a driver's burst, a slow executor turn)
SPIN_S = 0.1  # [s] the executor's longest wait before it looks at the context again


def split_ns(stamp_ns: int) -> tuple[int, int]:
    """[ns] as ROS's (sec, nanosec) of builtin_interfaces/Time and Duration."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return sec, nanosec


@functools.cache
def _tf_types():
    """rosbags' ROS 2 Kilted type store: it knows tf2_msgs without the package (no tf2_msgs wheel exists)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_KILTED)


def tf_cdr(record: TransformsOut) -> bytes:
    """A `tf2_msgs/msg/TFMessage` as CDR bytes (encapsulation header included, as rclpy's raw publish takes them)."""
    store = _tf_types()
    types = store.types
    Time, Header = types["builtin_interfaces/msg/Time"], types["std_msgs/msg/Header"]
    Vector3, Quaternion = types["geometry_msgs/msg/Vector3"], types["geometry_msgs/msg/Quaternion"]
    Transform, Stamped = types["geometry_msgs/msg/Transform"], types["geometry_msgs/msg/TransformStamped"]
    transforms = [
        Stamped(
            header=Header(stamp=Time(*split_ns(t.stamp_ns)), frame_id=t.parent),
            child_frame_id=t.child,
            transform=Transform(translation=Vector3(*t.translation), rotation=Quaternion(*t.rotation)),
        )
        for t in record.transforms
    ]
    message = types["tf2_msgs/msg/TFMessage"](transforms=transforms)
    return bytes(store.serialize_cdr(message, "tf2_msgs/msg/TFMessage"))


class RosNode:
    """One rclpy node in a context of its own, with ROS's signal handlers left out (the service's own stop the
    process, `shared/runtime/signals.py`), and reliable publishers made ahead of the first message so that
    subscribers can discover them before the service says it is ready."""

    def __init__(self, name: str, log: logging.Logger):
        try:
            import rclpy
            from rclpy.signals import SignalHandlerOptions
        except ImportError as exc:
            raise HandmapError(
                f"the ros2 service needs rclpy ({exc}): pip install -e '.[ros2]', or source a ROS 2 installation"
            ) from None
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, String
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

        self.log = log
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(name, context=self.context)
        self.reliable = QoSProfile(
            depth=QOS_DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE
        )
        self.latched = QoSProfile(
            depth=1,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL,
        )
        self._types = {
            JointStateOut: JointState,
            ArrayOut: Float64MultiArray,
            TrajectoryOut: JointTrajectory,
            DescriptionOut: String,
        }
        self._point = JointTrajectoryPoint
        self._publishers: dict[str, Any] = {}  # topic -> rclpy Publisher (of a message type known at run time)
        self._joint_states: dict[str, JointStateCdr] = {}  # topic -> the CDR writer of its JointStates' names
        self._subscriptions: list[Any] = []
        self.executor: Any = None  # an rclpy executor, once `spin` runs one
        self._spinner: threading.Thread | None = None
        self._stopping = threading.Event()

    def advertise(self, record_kind: type, topic: str) -> None:
        """A publisher for records of `record_kind` on `topic` (a robot_description is latched)."""
        # (TFMessage's class: the service has made sure it can be had)
        msg_type = tf_message_class() if record_kind is TransformsOut else self._types[record_kind]
        qos = self.latched if record_kind is DescriptionOut else self.reliable
        self._publishers[topic] = self.node.create_publisher(msg_type, topic, qos)

    def advertised(self, topic: str) -> bool:
        return topic in self._publishers

    def publish(self, record: JointStateOut | ArrayOut | TrajectoryOut | DescriptionOut | TransformsOut) -> None:
        publisher = self._publishers[record.topic]
        if isinstance(record, JointStateOut):  # (the commands' and the PH's: up to 1 kHz a hand, looked at first)
            # Raw CDR, laid out once per topic and names (shared/wire/messages/ros2_cdr.py, as rmw_zenoh's keys
            # carry it): one struct.pack a command, where a JointState built in Python and converted by rclpy
            # costs tens of µs at up to 1 kHz a hand. Subscribers decode the same message (tests/test_ros2_cdr.py).
            encoder = self._joint_states.get(record.topic)
            if encoder is None or encoder.names != tuple(record.names):
                encoder = self._joint_states[record.topic] = JointStateCdr(record.names)
            publisher.publish(encoder.encode(record.stamp_ns, record.positions))
            return
        if isinstance(record, TransformsOut):
            publisher.publish(tf_cdr(record))  # raw CDR: rclpy takes serialized bytes for an importable type
            return
        msg = self._types[type(record)]()
        if isinstance(record, ArrayOut):
            msg.data = list(record.positions)
        elif isinstance(record, TrajectoryOut):
            msg.header.stamp.sec, msg.header.stamp.nanosec = split_ns(record.stamp_ns)
            msg.joint_names = list(record.names)
            point = self._point(positions=list(record.positions))
            point.time_from_start.sec, point.time_from_start.nanosec = split_ns(record.time_from_start_ns)
            msg.points = [point]
        else:
            msg.data = record.urdf
        publisher.publish(msg)

    def subscribe_joint_states(self, topic: str, on_state: Callable[[JointStateIn], None]) -> None:
        """Every `sensor_msgs/JointState` on `topic` to `on_state`, as a record, on the executor's thread (`spin`).
        Best effort and keep last STATE_DEPTH: it matches a driver's reliable publisher and a best-effort one
        (sensor data QoS) alike, and a state that comes late is worth less than the next one."""
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState

        qos = QoSProfile(depth=STATE_DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)

        def record(msg) -> JointStateIn:
            stamp = msg.header.stamp
            return JointStateIn(stamp.sec * 1_000_000_000 + stamp.nanosec, tuple(msg.name), tuple(msg.position))

        # A wake of the executor takes every message already waiting: an executor turn costs several times a
        # message's own work (a robot at 250 Hz on a loaded host left the history full, 0.4 s behind, when each
        # message had a turn of its own).
        def on_message(msg) -> None:
            on_state(record(msg))
            with subscription.handle:
                while (taken := subscription.handle.take_message(JointState, False)) is not None:
                    on_state(record(taken[0]))

        subscription = self.node.create_subscription(JointState, topic, on_message, qos)
        self._subscriptions.append(subscription)

    def spin(self) -> None:
        """Run the subscriptions' callbacks on a thread of their own, until `close` (publishing needs none)."""
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._spinner = threading.Thread(target=self._spin, name="ros2-executor", daemon=True)
        self._spinner.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException

        assert self.executor is not None  # (made by spin)
        try:
            while not self._stopping.is_set() and self.context.ok():
                self.executor.spin_once(timeout_sec=SPIN_S)
        except ExternalShutdownException:
            pass

    def subscription_count(self, topic: str) -> int:
        """The subscribers the publisher on `topic` has matched."""
        return self._publishers[topic].get_subscription_count()

    def close(self) -> None:
        import rclpy

        self._stopping.set()
        if self._spinner is not None:
            self._spinner.join(10 * SPIN_S)
        if self.executor is not None:
            self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
