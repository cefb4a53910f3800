"""The ros2 service: a session's joint commands, PH joints, TF and hand URDFs published on ROS 2, one rclpy node.

Per target hand, each command goes out as a `sensor_msgs/JointState` (default), a `std_msgs/Float64MultiArray`
(ros2_control's forward_command_controller) or a one-point `trajectory_msgs/JointTrajectory`
(joint_trajectory_controller), with the joint names and order of the hand's `[ros2]` table (hand.toml) and the
PH frame's capture time as its stamp. Reliable QoS, depth 1000. ROS_DOMAIN_ID and the rest of ROS 2's environment
apply as to any ROS node. Needs rclpy: `pip install -e ".[ros2]"`, or a sourced ROS 2 (Kilted).
"""

from __future__ import annotations

import argparse
import os

from shared.runtime.service import add_common_arguments, add_cpu_latency_argument

NAME = "ros2"


def _env_list(name: str) -> list[str]:
    return [item for item in (os.environ.get(name) or "").split(",") if item.strip()]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    add_cpu_latency_argument(parser)  # (a command's last hop to the robot: as much the command path as the mapper)
    env = os.environ.get
    parser.add_argument(
        "--hand",
        dest="hands",
        action="append",
        default=None,
        help="target hand whose commands go to ROS 2 (repeatable) [env HANDMAP_HANDS, comma-separated; allegro]",
    )
    parser.add_argument("--primary", default=env("HANDMAP_PRIMARY", "paradigmatic"), help="primary hand")
    parser.add_argument(
        "--command-type",
        action="append",
        default=None,
        metavar="HAND=TYPE",
        help="a hand's command message: joint_state (sensor_msgs/JointState), array (std_msgs/Float64MultiArray, "
        "forward_command_controller) or trajectory (trajectory_msgs/JointTrajectory, joint_trajectory_controller) "
        "(repeatable) [env HANDMAP_ROS2_COMMAND_TYPES, comma-separated; joint_state]",
    )
    parser.add_argument(
        "--topic",
        action="append",
        default=None,
        metavar="HAND=TOPIC",
        help="a hand's command topic (repeatable) [env HANDMAP_ROS2_TOPICS, comma-separated; "
        "/handmap/<hand>/joint_command]",
    )
    parser.add_argument(
        "--rate",
        type=float,
        default=float(env("HANDMAP_RATE") or 500.0),
        help="the command rate [Hz] (a hand's HANDMAP_HAND_RATES entry overrides it): a trajectory point's "
        "time_from_start is one period [env HANDMAP_RATE; 500]",
    )
    parser.add_argument(
        "--ph-topic",
        default=env("HANDMAP_ROS2_PH_TOPIC") or "/handmap/ph/joint_states",
        help="the PH's joints as sensor_msgs/JointState; 'none': not published [env HANDMAP_ROS2_PH_TOPIC; "
        "%(default)s]",
    )
    parser.add_argument(
        "--tf",
        action=argparse.BooleanOptionalAction,
        default=(env("HANDMAP_ROS2_TF") or "on") != "off",
        help="the PH's and the hands' link poses on /tf (tf2_msgs/TFMessage: a system ROS 2's, else its type "
        "support built once with the wheels' rosidl generators and a C compiler) "
        "[env HANDMAP_ROS2_TF=on|off; on]",
    )
    parser.add_argument(
        "--wait-for-subscribers",
        type=float,
        default=float(env("HANDMAP_ROS2_WAIT_SUBSCRIBERS") or 0.0),
        metavar="S",
        help="before announcing itself ready, wait up to S seconds for a ROS subscriber on every command topic, so "
        "that the first commands of a session reach them (a driver started first) [env "
        "HANDMAP_ROS2_WAIT_SUBSCRIBERS; 0: no wait]",
    )
    parser.add_argument(
        "--robot-state",
        action="append",
        default=None,
        metavar="HAND=TOPIC",
        help="a robot's measured joints (sensor_msgs/JointState on TOPIC, named as the hand's [ros2] table) as "
        "th/HAND/state, in the simulator's place (repeatable; HAND one of --hand) [env HANDMAP_ROS2_ROBOT_STATES, "
        "comma-separated; none]",
    )
    parser.add_argument(
        "--robot-stale-after",
        type=float,
        default=float(env("HANDMAP_ROS2_ROBOT_STALE_S") or 0.25),
        metavar="S",
        help="no robot state for S seconds: its last state again, flagged stale, until the robot is back (drivers "
        "publish at 50 Hz and faster) "
        "[env HANDMAP_ROS2_ROBOT_STALE_S; %(default)g]",
    )
    parser.add_argument(
        "--input-topic",
        default=env("HANDMAP_ROS2_INPUT_TOPIC") or None,
        metavar="TOPIC",
        help="a glove's or tracker's PH joints (sensor_msgs/JointState, the primary hand's 20 joints) republished "
        "as ph/joints, the session's input [env HANDMAP_ROS2_INPUT_TOPIC; none]",
    )
    parser.add_argument(
        "--node-name", default=env("HANDMAP_ROS2_NODE") or "handmap", help="the ROS 2 node's name [%(default)s]"
    )


def run(args: argparse.Namespace) -> int:
    from services.ros2.service import serve
    from shared.runtime.service import run_service

    args.hands = args.hands or _env_list("HANDMAP_HANDS") or ["allegro"]
    if args.command_type is None:
        args.command_type = _env_list("HANDMAP_ROS2_COMMAND_TYPES")
    if args.topic is None:
        args.topic = _env_list("HANDMAP_ROS2_TOPICS")
    if args.robot_state is None:
        args.robot_state = _env_list("HANDMAP_ROS2_ROBOT_STATES")
    return run_service(NAME, args, serve)
