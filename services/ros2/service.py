"""The ros2 service: `Ros2Node` (shared/nodes/ros2_bridge.py) between Zenoh and one rclpy node, which only move
its messages; its options are in __init__.py."""

from __future__ import annotations

import argparse
import functools
import os
import subprocess
import threading
import time
from collections.abc import Mapping

import zenoh

from services.ros2.ros import RosNode
from services.ros2.tf2_type import TypeSupportError, tf_message_class
from shared.core.errors import ParameterError
from shared.core.hand_rates import checked_rate, hand_rates_from
from shared.core.sides import sides_of
from shared.models.hands.registry import load_config
from shared.nodes.base import Envelope
from shared.nodes.ros2_bridge import TF_TOPIC, HandOutput, Ros2BridgeConfig, Ros2Node, TransformsOut, ros_topic
from shared.nodes.ros2_inputs import JointStateIn
from shared.runtime.service import ServiceContext
from shared.wire.transport.channels import Outlet


def per_hand(items: list[str], option: str, hands: list[str]) -> dict[str, str]:
    """`HAND=VALUE` items as {hand name: value}, each hand one of `hands` (names or folders, matched by their
    configs' names) and given once."""
    names = {load_config(h).name for h in hands}
    out: dict[str, str] = {}
    for item in items:
        hand, sep, value = item.rpartition("=")
        if not sep or not hand.strip() or not value.strip():
            raise ParameterError(f"{option} {item!r}: expected HAND=VALUE, e.g. allegro=array")
        name = load_config(hand.strip()).name
        if name not in names:
            raise ParameterError(f"{option} {item!r}: {hand} is not one of the hands {sorted(names)}")
        if name in out:
            raise ParameterError(f"{option}: hand {name!r} is given twice")
        out[name] = value.strip()
    return out


def config_from(args: argparse.Namespace, environ: Mapping[str, str] = os.environ) -> Ros2BridgeConfig:
    types = per_hand(args.command_type, "--command-type", args.hands)
    topics = per_hand(args.topic, "--topic", args.hands)
    rates = hand_rates_from(environ)
    checked_rate(args.rate, f"--rate {args.rate:g}")
    outputs = []
    for hand in args.hands:
        name = load_config(hand).name
        rate = rates.get(name, args.rate)
        outputs.append(HandOutput(hand, types.get(name, "joint_state"), topics.get(name), round(1e9 / rate)))
    ph_topic = None if args.ph_topic.lower() == "none" else args.ph_topic
    if not args.robot_stale_after > 0:
        raise ParameterError(f"--robot-stale-after {args.robot_stale_after:g}: expected > 0 s")
    return Ros2BridgeConfig(
        tuple(outputs),
        args.primary,
        ph_topic,
        tf=args.tf,
        robots=tuple(per_hand(args.robot_state, "--robot-state", args.hands).items()),
        robot_stale_after_ns=round(args.robot_stale_after * 1e9),
        input_topic=args.input_topic,
        sides=sides_of(environ.get("HANDMAP_SIDES") or "right"),  # the graph's PH sides, as the source's --sides
    )


SUBSCRIBER_POLL_S = 0.01  # [s] how often the wait for subscribers looks at the publishers' matches


def wait_for_subscribers(ctx: ServiceContext, ros: RosNode, topics: list[str], timeout_s: float) -> None:
    """Wait (up to `timeout_s` [s], or a stop) until every topic's publisher has matched a subscriber: the
    publisher's own count, so a reliable message sent afterwards reaches it."""
    if timeout_s <= 0:
        return
    deadline = time.monotonic() + timeout_s
    waiting = list(topics)
    while waiting and time.monotonic() < deadline and not ctx.stop.wait(SUBSCRIBER_POLL_S):
        waiting = [t for t in waiting if ros.subscription_count(t) == 0]
    if waiting:
        ctx.log.warning("no ROS subscriber on %s after %.1f s; going on", ", ".join(waiting), timeout_s)


class Stepper:
    """The node stepped under one lock, from Zenoh's threads (the session's messages), the ROS executor's (the
    robots' and the glove's JointStates) and the watchdog's (the clock alone); what it yields goes to rclpy or to
    the stream's Outlet. A ROS failure at one message (an rmw error, a shutdown racing it) is counted, the first
    few logged; a put on Zenoh from the ROS executor's thread, which outlives the session by a moment at the stop,
    is dropped."""

    def __init__(self, ctx: ServiceContext, node: Ros2Node, ros: RosNode):
        self.ctx, self.node, self.ros = ctx, node, ros
        self.lock = threading.Lock()
        self.outlets = {s: Outlet(ctx.session, ctx.keys.key(s), ctx.name, latest_value=False) for s in node.publishes}
        self.failures = 0
        self.unadvertised = 0  # ROS records for a topic without its publisher yet (/tf: `advertise_tf`)
        self.closed = False

    def close(self) -> None:
        """No step after this returns: Zenoh's and ROS's callbacks go on until the session closes, and what the
        service reports it published must be all it published."""
        with self.lock:
            self.closed = True

    def __call__(self, inputs: list[Envelope]) -> None:
        with self.lock:
            if self.closed:
                return
            for out in self.node.step(inputs, time.time_ns()):
                topic = ros_topic(out.stream)
                if topic is None:
                    self._put(out)
                    continue
                if not self.ros.advertised(topic):
                    self.unadvertised += 1
                    continue
                try:
                    self.ros.publish(out.message)
                except Exception as exc:
                    self.failures += 1
                    if self.failures <= 5:
                        self.ctx.log.warning("ROS publish on %s failed: %s", topic, exc)

    def _put(self, out: Envelope) -> None:
        try:
            self.outlets[out.stream].put(out.message)
        except zenoh.ZError:
            if not self.ctx.stop.is_set():
                raise


def advertise_tf(ctx: ServiceContext, step: Stepper) -> None:
    """/tf's publisher, once TFMessage's type support is had: at once where it is cached or tf2_msgs imports,
    else after its build (tf2_type.py, 10-30 s once), which must not hold up the commands; till then the TF
    records are counted as `ros_unadvertised`."""
    try:
        tf_message_class()
    except (TypeSupportError, ImportError, OSError, subprocess.TimeoutExpired) as exc:
        ctx.log.warning("/tf is not published: no type support for tf2_msgs/TFMessage here (%s)", exc)
        return
    with step.lock:
        step.ros.advertise(TransformsOut, TF_TOPIC)
    ctx.log.info("/tf publisher made (tf2_msgs/TFMessage)")


WATCHDOG_S = 0.01  # [s] the node's clock without input: a silent robot's stale repeats (`STALE_REPEAT_NS`)


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    config = config_from(args)
    node = Ros2Node(config, ctx.rejections, ctx.log)
    ros = RosNode(args.node_name, ctx.log)
    ctx.on_close.append(ros.close)
    for topic, kind in node.ros_publishers.items():
        if kind is not TransformsOut:  # (/tf's publisher once its type support is had: `advertise_tf`)
            ros.advertise(kind, topic)
    step = Stepper(ctx, node, ros)
    if config.tf:
        threading.Thread(target=advertise_tf, args=(ctx, step), name="tf-type-support", daemon=True).start()
    serving = threading.Event()  # set once this process is the live service (a standby: at its take-over)

    def on_joint_state(stream: str, msg: JointStateIn) -> None:
        if serving.is_set():  # (a standby's subscriptions match ahead; what comes is the live process's to take)
            step([Envelope(stream, msg)])

    def on_sample(stream: str, sample: zenoh.Sample) -> None:
        step([Envelope(stream, sample.payload.to_bytes())])

    ros_streams = {stream: ros_in for stream in node.subscribes if (ros_in := ros_topic(stream)) is not None}
    for stream, ros_in in ros_streams.items():
        ros.subscribe_joint_states(ros_in, functools.partial(on_joint_state, stream))
    if node.ros_subscriptions:
        ros.spin()
    # The wait for subscribers (`--wait-for-subscribers`) before anything is published; a warm standby makes it
    # before it announces itself and idles, so that its first command after a take-over reaches subscribers
    # already matched (DDS discovery and matching take seconds).
    wait_for_subscribers(ctx, ros, [h.topic for h in node.bridge.hands.values()], args.wait_for_subscribers)
    if not ctx.take_over():
        return
    serving.set()
    for name in node.counters():
        ctx.counters[name] = functools.partial(lambda name: node.counters()[name], name)
    ctx.counters["ros_publish_failures"] = lambda: step.failures
    ctx.counters["ros_unadvertised"] = lambda: step.unadvertised
    for stream in node.subscribes:
        if stream not in ros_streams:
            ctx.session.declare_subscriber(ctx.keys.key(stream), functools.partial(on_sample, stream))
    if node.robots:

        def watchdog() -> None:
            while not ctx.stop.wait(WATCHDOG_S):
                step([])

        threading.Thread(target=watchdog, name="robot-watchdog", daemon=True).start()
    step([])  # the first step: the hands' URDFs, latched (transient local keeps them for late subscribers)
    bridge = node.bridge
    ctx.log.info(
        "ROS 2 node %r (domain %s): %s; PH joints %s; /tf %s",
        args.node_name,
        os.environ.get("ROS_DOMAIN_ID", "0"),
        ", ".join(f"{n} {h.output.command_type} on {h.topic}" for n, h in bridge.hands.items()),
        ", ".join(s.topic for s in bridge.ph_sides.values() if s.topic is not None) or "off",
        "on" if config.tf else "off",
    )
    ctx.ready()
    ctx.wait_for_stop()
    step.close()
    ctx.log.info(
        "published %s commands, %d PH joint states, %d TF messages (%d before /tf's publisher); rejected %s",
        dict(bridge.published),
        node.ph_joint_states,
        node.tf_messages - step.unadvertised,
        step.unadvertised,
        dict(ctx.rejections.counts) or "none",
    )
