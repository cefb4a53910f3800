"""A glove's stand-in for the tests: a real rclpy node publishing the PH's 20 joint angles as
`sensor_msgs/JointState`. `python tests/ros2_glove.py --topic TOPIC [--rate HZ] [--bad]`

The joints go in the reverse of the primary hand's ROS order (a driver's order is its own), named as its
`[ros2]` table says, each stamped with this process's clock, moving slowly between each joint's limits. With
`--bad`, the 50th message is one with a joint name the hand does not have (by then the subscriber has matched
this publisher both ways: it has received the ones before). At SIGTERM/SIGINT it prints one JSON
line: {"published": [[stamp_ns, [positions in canonical order]], ...]} (the good ones).
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.models.hands import load_hand

BAD_AT = 50  # the bad message's place among those sent


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--topic", default="/glove/joint_states")
    p.add_argument("--rate", type=float, default=100.0)
    p.add_argument("--bad", action="store_true")
    args = p.parse_args()
    kin = load_hand("paradigmatic")
    ros2 = kin.config.ros2
    names, order = list(reversed(ros2.names)), list(reversed(ros2.order))
    low, high = kin.lower, kin.upper

    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("handmap_glove", context=context)
    qos = QoSProfile(depth=100, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    out = node.create_publisher(JointState, args.topic, qos)
    published: list[tuple[int, list[float]]] = []
    start = time.monotonic()
    sent = 0

    def on_tick() -> None:
        nonlocal sent
        if out.get_subscription_count() == 0:
            return
        sent += 1
        bad = args.bad and sent == BAD_AT
        now = time.time_ns()
        phase = 0.5 - 0.4 * math.cos(2 * math.pi * 0.5 * (time.monotonic() - start))  # 0.1 .. 0.9 of the range
        q = (low + phase * (high - low)).tolist()
        msg = JointState(name=[*names[:-1], "glove_wrist"] if bad else names)
        msg.position = [q[i] for i in order]
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
        out.publish(msg)
        if bad:
            return
        published.append((now, q))

    node.create_timer(1.0 / args.rate, on_tick)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.01)
    print(json.dumps({"published": published}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
