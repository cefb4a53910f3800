"""A ROS 2 subscriber for `handmap bench ros2` and the tests: `python -m shared.apps.bench.ros2_listener
[--stamps N] TYPE:TOPIC ...` (or `python tests/ros2_listener.py`) subscribes (reliable, depth 1000;
`robot_description` topics transient local). It prints {"matched": TOPIC} once a publisher is discovered on each
topic, and exits 0 on SIGTERM or SIGINT.

- By default it writes one JSON line per message to stdout: {"topic", "type", "received_ns" (time.time_ns() in
  the callback), and the message's fields}. For the tests, which compare every value.
- `--stamps N` (the benchmark, one JointState or trajectory topic): no executor, no callback: the loop waits on
  rclpy's wait set, takes every waiting message as CDR bytes and notes (header.stamp read off them,
  time.time_ns()) into arrays preallocated for N messages (`spin_stamps`); it prints {"count", "last_stamp_ns"} at most
  every PROGRESS_S, and at the stop one line {"stamps_ns": [...], "received_ns": [...]}. A JSON line per
  message costs the callback its encoding and, once the reader falls behind, a blocking write into a full pipe:
  the subscription's queue then grows (hundreds of ms at 1 kHz) and the bench measured its own listener.

TYPE is joint_state, array, trajectory or string, or tf (tf2_msgs/TFMessage) where the caller has put its class
in `TYPES` (tests/ros2_listener.py: the ros2 service's build of it, services/ros2/tf2_type.py).
"""

from __future__ import annotations

import json
import signal
import struct
import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

STAMP = struct.Struct("<iI")  # builtin_interfaces/Time in little-endian CDR
TYPES = {"joint_state": JointState, "array": Float64MultiArray, "trajectory": JointTrajectory, "string": String}
DISCOVERY_POLL_S = 0.01  # [s] how often the publishers' discovery is looked at
SPIN_S = 0.1  # [s] the longest wait for a message before the stop flag is looked at again
PROGRESS_S = 0.05  # [s] the least time between two progress lines of --stamps
DEPTH = 1000  # [messages] the subscription's history: a second at 1 kHz of a callback held up
# (rclpy's EventsExecutor, tried for its lower cost a message, spun at ~56 % of a core while idle and did not
# return from its spin at shutdown here: not used.)


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def fields(kind: str, msg) -> dict:
    if kind == "joint_state":
        return {"stamp_ns": stamp_ns(msg.header.stamp), "names": list(msg.name), "positions": list(msg.position)}
    if kind == "array":
        return {"positions": list(msg.data)}
    if kind == "trajectory":
        (point,) = msg.points
        return {
            "stamp_ns": stamp_ns(msg.header.stamp),
            "names": list(msg.joint_names),
            "positions": list(point.positions),
            "time_from_start_ns": stamp_ns(point.time_from_start),
        }
    if kind == "tf":
        return {
            "transforms": [
                {
                    "stamp_ns": stamp_ns(t.header.stamp),
                    "parent": t.header.frame_id,
                    "child": t.child_frame_id,
                    "translation": [t.transform.translation.x, t.transform.translation.y, t.transform.translation.z],
                }
                for t in msg.transforms
            ]
        }
    return {"data": msg.data}


def cdr_stamp_ns(raw: bytes) -> int:
    """[ns] `header.stamp` of a serialized JointState or JointTrajectory: after CDR's 4-byte encapsulation header,
    the header's `builtin_interfaces/Time` comes first (int32 sec, uint32 nanosec, little-endian)."""
    sec, nanosec = STAMP.unpack_from(raw, 4)
    return sec * 1_000_000_000 + nanosec


class StampLog:
    """(header.stamp, receive time) [ns] of up to `capacity` messages, in arrays made before the first one
    (what arrives beyond them is counted, not kept)."""

    def __init__(self, capacity: int):
        self.stamps_ns = np.zeros(capacity, dtype=np.int64)
        self.received_ns = np.zeros(capacity, dtype=np.int64)
        self.count = 0

    def note(self, stamp: int, received: int) -> None:
        i = self.count
        if i < len(self.stamps_ns):
            self.stamps_ns[i], self.received_ns[i] = stamp, received
        self.count = i + 1

    def progress(self) -> dict:
        kept = min(self.count, len(self.stamps_ns))
        return {"count": self.count, "last_stamp_ns": int(self.stamps_ns[kept - 1]) if kept else 0}

    def dump(self) -> dict:
        kept = min(self.count, len(self.stamps_ns))
        return {"stamps_ns": self.stamps_ns[:kept].tolist(), "received_ns": self.received_ns[:kept].tolist()}


def spin_stamps(node, context, log: StampLog, subscriptions: list, stop: threading.Event, write) -> None:
    """Notes every message of `subscriptions` into `log` until `stop`, waiting on rclpy's wait set itself and
    taking each message as serialized bytes: the calls an executor makes, without its Python bookkeeping of
    callbacks, tasks and guard conditions (~50-100 us a wake here), which a robot's driver in C++ does not pay
    and the hop's figure should not hold."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    wait_set = _rclpy.WaitSet(len(subscriptions), 0, 0, 0, 0, 0, context.handle)
    waiting = {sub.topic_name for sub in subscriptions}
    next_progress = 0.0
    while not stop.is_set():
        wait_set.clear_entities()
        for sub in subscriptions:
            wait_set.add_subscription(sub.handle)
        wait_set.wait(int(1e9 * (DISCOVERY_POLL_S if waiting else SPIN_S)))
        for sub in subscriptions:
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                    log.note(cdr_stamp_ns(taken[0]), time.time_ns())
        for topic in [t for t in waiting if node.count_publishers(t) > 0]:
            write({"matched": topic})
            waiting.discard(topic)
        if time.monotonic() >= next_progress:
            write(log.progress())
            next_progress = time.monotonic() + PROGRESS_S
    write(log.dump())


def spin_callbacks(node, context, topics: list[str], stop: threading.Event, write) -> None:
    """The subscriptions' callbacks run by an executor until `stop`."""
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    waiting = list(topics)
    while not stop.is_set():  # each turn waits for a message, at most a discovery poll's time
        executor.spin_once(timeout_sec=DISCOVERY_POLL_S if waiting else SPIN_S)
        for topic in [t for t in waiting if node.count_publishers(t) > 0]:
            write({"matched": topic})
            waiting.remove(topic)
    executor.shutdown()


def parse(argv: list[str]) -> tuple[int | None, list[str]]:
    if argv[:1] == ["--stamps"]:
        return int(argv[1]), argv[2:]
    return None, argv


def main(argv: list[str]) -> int:
    capacity, specs = parse(argv)
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("handmap_test_listener", context=context)
    lock = threading.Lock()
    log = StampLog(capacity) if capacity is not None else None

    def write(line: dict) -> None:
        with lock:
            sys.stdout.write(json.dumps(line) + "\n")
            sys.stdout.flush()

    topics = []
    stamped: list = []
    for spec in specs:
        kind, _, topic = spec.partition(":")
        latched = topic.endswith("robot_description")
        qos = QoSProfile(
            depth=1 if latched else DEPTH,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        if log is not None:
            stamped.append(node.create_subscription(TYPES[kind], topic, lambda _: None, qos, raw=True))
            topics.append(topic)
            continue

        def on_message(msg, kind=kind, topic=topic) -> None:
            received_ns = time.time_ns()
            write({"topic": topic, "type": kind, "received_ns": received_ns, **fields(kind, msg)})

        node.create_subscription(TYPES[kind], topic, on_message, qos)
        topics.append(topic)
    if log is not None:
        spin_stamps(node, context, log, stamped, stop, write)
    else:
        spin_callbacks(node, context, topics, stop, write)
    node.destroy_node()
    rclpy.shutdown(context=context)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
