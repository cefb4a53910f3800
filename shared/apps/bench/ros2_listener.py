"""A ROS 2 subscriber for `handmap bench ros2` and the tests: `python -m shared.apps.bench.ros2_listener
TYPE:TOPIC ...` (or `python tests/ros2_listener.py`) subscribes
(reliable, depth 1000; `robot_description` topics transient local) and writes one JSON line per message to stdout:
{"topic", "type", "received_ns" (time.time_ns() in the callback), and the message's fields}. It prints
{"matched": TOPIC} once a publisher is discovered on each topic, and exits 0 on SIGTERM or SIGINT.

TYPE is joint_state, array, trajectory or string.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from trajectory_msgs.msg import JointTrajectory

TYPES = {"joint_state": JointState, "array": Float64MultiArray, "trajectory": JointTrajectory, "string": String}
DISCOVERY_POLL_S = 0.01  # [s] how often the publishers' discovery is looked at
SPIN_S = 0.1  # [s] the longest wait for a message before the stop flag is looked at again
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
    return {"data": msg.data}


def main(specs: list[str]) -> int:
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("handmap_test_listener", context=context)
    lock = threading.Lock()

    def write(line: dict) -> None:
        with lock:
            sys.stdout.write(json.dumps(line) + "\n")
            sys.stdout.flush()

    topics = []
    for spec in specs:
        kind, _, topic = spec.partition(":")
        latched = topic.endswith("robot_description")
        qos = QoSProfile(
            depth=1 if latched else 1000,
            history=HistoryPolicy.KEEP_LAST,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )

        def on_message(msg, kind=kind, topic=topic) -> None:
            received_ns = time.time_ns()
            write({"topic": topic, "type": kind, "received_ns": received_ns, **fields(kind, msg)})

        node.create_subscription(TYPES[kind], topic, on_message, qos)
        topics.append(topic)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    waiting = list(topics)
    while not stop.is_set():  # each turn waits for a message, at most a discovery poll's time
        executor.spin_once(timeout_sec=DISCOVERY_POLL_S if waiting else SPIN_S)
        for topic in [t for t in waiting if node.count_publishers(t) > 0]:
            write({"matched": topic})
            waiting.remove(topic)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
