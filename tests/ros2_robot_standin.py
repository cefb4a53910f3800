"""A robot hand's stand-in for the tests: a real rclpy node that takes handmap's commands and answers with its
measured joints, as a driver does. `python tests/ros2_robot_standin.py --delay-ms D --tau-ms T [...]`

It subscribes to the `sensor_msgs/JointState` commands (reliable), and at `--rate` publishes `/joint_states`
(stamped with its own clock) following them: the newest command received at least D ms before, through a
first-order lag of time constant T ms (exact discretization over each period's measured length). With `--bad`,
after its 50th state (the service has matched it both ways by then), it also publishes one bad state of each
class the service rejects (an unknown joint name, names and positions of different lengths, a NaN, a stamp going
back). With `--silent-after S` it stops publishing S seconds after the first command (a robot gone quiet), and
keeps running.

Stdout, JSON lines: {"matched": TOPIC} once the command publisher is discovered; at SIGTERM/SIGINT
{"commands", "states", "bad", "end_to_end_us": {p50, p99, max, mean}} (end to end = a command's receipt here −
its header.stamp, the PH frame's capture time).
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import signal
import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def set_stamp(msg: JointState, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)


BAD_AFTER = 50  # good states before the bad ones


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--command-topic", default="/handmap/allegro/joint_command")
    p.add_argument("--state-topic", default="/joint_states")
    p.add_argument("--delay-ms", type=float, default=40.0)
    p.add_argument("--tau-ms", type=float, default=20.0)
    p.add_argument("--rate", type=float, default=250.0, help="states a second [Hz]")
    p.add_argument("--bad", action="store_true")
    p.add_argument("--silent-after", type=float, default=math.inf, metavar="S")
    args = p.parse_args()

    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("handmap_robot_standin", context=context)
    reliable = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    states = node.create_publisher(JointState, args.state_topic, reliable)
    received: collections.deque[tuple[int, tuple[str, ...], np.ndarray]] = collections.deque()
    end_to_end: list[int] = []
    counts = {"commands": 0, "states": 0, "bad": 0}
    model: dict = {"names": None, "y": None, "u": None, "last_ns": None, "first_ns": None}
    delay_ns, tau_s = round(args.delay_ms * 1e6), args.tau_ms / 1e3

    def publish(names, positions, ns: int) -> None:
        msg = JointState(name=list(names), position=[float(v) for v in positions])
        set_stamp(msg, ns)
        states.publish(msg)

    def publish_bad(names: tuple[str, ...], q: np.ndarray) -> None:
        now = time.time_ns()
        publish((*names[:-1], "arm_elbow_joint"), q, now)  # a joint the hand does not have
        publish(names, q[:-1], now)  # names and positions of different lengths
        publish(names, np.where(np.arange(len(q)) == 0, np.nan, q), now)  # a NaN
        publish(names, q, now)  # a good one, then one stamped before it
        publish(names, q, now - 1_000_000)
        counts["bad"] += 4

    def on_command(msg: JointState) -> None:
        now = time.time_ns()
        end_to_end.append(now - stamp_ns(msg.header.stamp))
        received.append((now, tuple(msg.name), np.array(msg.position)))
        counts["commands"] += 1
        if model["first_ns"] is None:
            model["first_ns"] = now

    def on_tick() -> None:
        now = time.time_ns()
        while received and received[0][0] <= now - delay_ns:  # the newest command at least the delay old
            _, model["names"], model["u"] = received.popleft()
        if model["u"] is None:
            return
        if model["y"] is None:
            model["y"], model["last_ns"] = model["u"].copy(), now
        dt = (now - model["last_ns"]) / 1e9
        model["y"] += (1.0 - math.exp(-dt / tau_s)) * (model["u"] - model["y"])
        model["last_ns"] = now
        if (now - model["first_ns"]) / 1e9 > args.silent_after:
            return
        if args.bad and not counts["bad"] and counts["states"] >= BAD_AFTER:
            publish_bad(model["names"], model["y"])
            return  # (the next tick's stamp is after the bad ones')
        publish(model["names"], model["y"], now)
        counts["states"] += 1

    node.create_subscription(JointState, args.command_topic, on_command, reliable)
    node.create_timer(1.0 / args.rate, on_tick)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    matched = False
    while not stop.is_set():
        executor.spin_once(timeout_sec=0.01)
        if not matched and node.count_publishers(args.command_topic) > 0:
            matched = True
            print(json.dumps({"matched": args.command_topic}), flush=True)
    e2e = np.array(end_to_end, dtype=float) / 1e3
    stats = None
    if len(e2e):
        stats = {
            "p50": float(np.percentile(e2e, 50)),
            "p99": float(np.percentile(e2e, 99)),
            "max": float(e2e.max()),
            "mean": float(e2e.mean()),
        }
    print(json.dumps({**counts, "end_to_end_us": stats}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.shutdown(context=context)
    return 0


if __name__ == "__main__":
    sys.exit(main())
