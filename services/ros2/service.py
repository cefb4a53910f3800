"""The ros2 service: `Ros2Bridge` (shared/nodes/ros2_bridge.py) between Zenoh and one rclpy node; its options
are in __init__.py."""

from __future__ import annotations

import argparse
import functools
import os
import threading
import time
from collections.abc import Mapping

import zenoh
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from services.ros2.ros import RosNode
from shared.core.errors import MessageError, ParameterError
from shared.core.hand_rates import checked_rate, hand_rates_from
from shared.models.hands.registry import load_config
from shared.nodes.ros2_bridge import (
    ArrayOut,
    DescriptionOut,
    HandOutput,
    JointStateOut,
    Ros2Bridge,
    Ros2BridgeConfig,
    TrajectoryOut,
    TransformsOut,
    check_topic,
)
from shared.nodes.ros2_inputs import JointStateIn, PhJointsInput, RobotStateNode
from shared.runtime.service import ServiceContext
from shared.wire.messages import HandJoints, JointCommand
from shared.wire.transport.channels import Outlet

RECORD_OF_TYPE = {"joint_state": JointStateOut, "array": ArrayOut, "trajectory": TrajectoryOut}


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
    return Ros2BridgeConfig(tuple(outputs), args.primary, ph_topic)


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


def robots_from(args: argparse.Namespace, bridge: Ros2Bridge, ctx: ServiceContext) -> dict[str, RobotStateNode]:
    """{hand name: its robot state node} of `--robot-state HAND=TOPIC`; each hand one whose commands go out."""
    if not args.robot_stale_after > 0:
        raise ParameterError(f"--robot-stale-after {args.robot_stale_after:g}: expected > 0 s")
    robots = {}
    for name, topic in per_hand(args.robot_state, "--robot-state", args.hands).items():
        robots[name] = RobotStateNode(
            bridge.hands[name].output.hand,
            round(args.robot_stale_after * 1e9),
            check_topic(topic, f"--robot-state topic for {name}"),
            ctx.rejections,
            ctx.log,
        )
    return robots


class LockedOutlet:
    """An Outlet put from more than one thread (its header's sequence is one counter), and from the ROS
    executor's thread, which outlives the Zenoh session by a moment at the stop: a put then is dropped."""

    def __init__(self, outlet: Outlet, stop: threading.Event):
        self.outlet, self.lock, self.stop = outlet, threading.Lock(), stop

    def put(self, message) -> None:
        with self.lock:
            try:
                self.outlet.put(message)
            except zenoh.ZError:
                if not self.stop.is_set():
                    raise


WATCHDOG_S = 0.05  # [s] how often the robots' states are looked at for staleness


def serve_inputs(ctx: ServiceContext, args: argparse.Namespace, bridge: Ros2Bridge, ros: RosNode) -> dict:
    """The ROS 2 inputs: each robot's JointState as th/<hand>/state (a watchdog thread flags a silent one), and
    `--input-topic`'s as ph/joints. Returns the robots' nodes by hand name (commands' receipts go to them)."""
    robots = robots_from(args, bridge, ctx)
    outlets = {}
    for name, robot in robots.items():
        outlet = Outlet(ctx.session, ctx.keys.state(name), ctx.name, latest_value=False)
        outlets[name] = out = LockedOutlet(outlet, ctx.stop)

        def on_state(msg: JointStateIn, robot=robot, out=out) -> None:
            state = robot.on_joint_state(msg, time.time_ns())
            if state is not None:
                out.put(state)

        ros.subscribe_joint_states(robot.topic, on_state)
        ctx.counters[f"robot_states_{name}"] = functools.partial(getattr, robot, "states")
        ctx.counters[f"robot_stale_states_{name}"] = functools.partial(getattr, robot, "stale_states")
    if robots:

        def watchdog() -> None:
            while not ctx.stop.wait(WATCHDOG_S):
                for name, robot in robots.items():
                    state = robot.tick(time.time_ns())
                    if state is not None:
                        outlets[name].put(state)

        threading.Thread(target=watchdog, name="robot-watchdog", daemon=True).start()
    if args.input_topic:
        ph = PhJointsInput(args.primary, ctx.rejections)
        frames = LockedOutlet(Outlet(ctx.session, ctx.keys.ph_joints, ctx.name, latest_value=False), ctx.stop)

        def on_ph(msg: JointStateIn) -> None:
            frame = ph.on_joint_state(msg)
            if frame is not None:
                frames.put(frame)

        taken = {bridge.config.ph_topic, *(h.topic for h in bridge.hands.values())}
        if args.input_topic in taken:
            raise ParameterError(f"--input-topic {args.input_topic}: the service publishes on it itself")
        ros.subscribe_joint_states(check_topic(args.input_topic, "--input-topic"), on_ph)
        ctx.counters["frames_published"] = lambda: ph.frames
    if robots or args.input_topic:
        ros.spin()
    return robots


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    bridge = Ros2Bridge(config_from(args), ctx.rejections)
    ros = RosNode(args.node_name, ctx.log)
    ctx.on_close.append(ros.close)
    robots = serve_inputs(ctx, args, bridge, ros)
    published = {"ph": 0, "tf": 0}
    failures = {"n": 0}

    def publish(record) -> None:
        try:
            ros.publish(record)
        except Exception as exc:  # a ROS failure at one message (rmw error, a shutdown racing it) must not kill the
            failures["n"] += 1  # Zenoh thread it runs on: counted, the first few logged
            if failures["n"] <= 5:
                ctx.log.warning("ROS publish on %s failed: %s", record.topic, exc)

    for name, hand in bridge.hands.items():
        ros.advertise(RECORD_OF_TYPE[hand.output.command_type], hand.topic)
        ctx.counters[f"ros_commands_{name}"] = functools.partial(bridge.published.__getitem__, name)
    for description in bridge.descriptions():
        ros.advertise(DescriptionOut, description.topic)
        ros.publish(description)  # once: transient local keeps it for late subscribers
    if bridge.config.ph_topic is not None:
        ros.advertise(JointStateOut, bridge.config.ph_topic)
    tf = args.tf and ros.tf_type is not None
    if args.tf and not tf:
        ctx.log.warning("tf2_msgs is not importable (no wheel exists; a sourced ROS 2 has it): /tf is not published")
    if tf:
        ros.advertise(TransformsOut, "/tf")
    ctx.counters["ros_ph_joint_states"] = lambda: published["ph"]
    ctx.counters["ros_tf_messages"] = lambda: published["tf"]
    ctx.counters["ros_publish_failures"] = lambda: failures["n"]

    def on_command(command: JointCommand, received_ns: int) -> None:
        record = bridge.on_command(command)
        if record is not None:
            publish(record)
            robot = robots.get(command.hand)
            if robot is not None:
                robot.on_command(command, received_ns)

    def on_ph_frame(frame: HandJoints, _received_ns: int) -> None:
        record = bridge.on_ph_frame(frame)
        if record is not None:
            publish(record)
            published["ph"] += 1

    def on_transforms(sample) -> None:
        try:
            message = FrameTransforms.FromString(sample.payload.to_bytes())
        except Exception as exc:  # protobuf's DecodeError, or bytes of another type
            ctx.rejections.reject(MessageError("undecodable", f"FrameTransforms does not parse ({exc})"), "transforms")
            return
        record = bridge.on_transforms(message)
        if record is not None and record.transforms:
            publish(record)
            published["tf"] += 1

    for name in bridge.hands:
        ctx.subscribe(ctx.keys.command(name), JointCommand, on_command, f"{name} command")
        if tf:
            ctx.session.declare_subscriber(ctx.keys.tf(name), on_transforms)
    if bridge.config.ph_topic is not None:
        ctx.subscribe(ctx.keys.ph_joints, HandJoints, on_ph_frame, "ph frame")
    if tf:
        ctx.session.declare_subscriber(ctx.keys.ph_tf, on_transforms)
    ctx.log.info(
        "ROS 2 node %r (domain %s): %s; PH joints %s; /tf %s",
        args.node_name,
        os.environ.get("ROS_DOMAIN_ID", "0"),
        ", ".join(f"{n} {h.output.command_type} on {h.topic}" for n, h in bridge.hands.items()),
        bridge.config.ph_topic or "off",
        "on" if tf else "off",
    )
    wait_for_subscribers(ctx, ros, [h.topic for h in bridge.hands.values()], args.wait_for_subscribers)
    ctx.ready()
    ctx.wait_for_stop()
    ctx.log.info(
        "published %s commands, %d PH joint states, %d TF messages; rejected %s",
        dict(bridge.published),
        published["ph"],
        published["tf"],
        dict(ctx.rejections.counts) or "none",
    )
