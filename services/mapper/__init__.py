"""The mapper service: one per target hand. Maps the newest primary-hand frame to a joint command.

It follows one side's primary hand (`--side`): a right robot hand the right PH's frames on ph/joints, a left one the
left PH's on ph/left/joints; a frame of the other side or of another PH model is rejected and counted.

Frames are taken newest-first: if mapping ever falls behind, older frames are skipped, never queued. Every
published command is finite and inside the target hand's limits (the mapping library guarantees it and the
command is checked again here before it leaves), and moves no joint faster than the mapping's
`max_joint_velocity`. When frames stop for `--stale-after` ms, the mapper republishes its last command marked
stale (every 100 ms while it lasts) and resumes from it, velocity-limited, when frames return.
"""

from __future__ import annotations

import argparse
import os

from shared.runtime.service import (
    add_common_arguments,
    add_cpu_latency_argument,
    add_mode_argument,
    add_stale_argument,
)

NAME = "mapper"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    env = os.environ.get
    parser.add_argument("--hand", default=env("HANDMAP_HAND"), required=env("HANDMAP_HAND") is None, help="target hand")
    parser.add_argument(
        "--side",
        choices=("left", "right"),
        help="the side of the primary hand to follow: its frames on ph/joints (right) or ph/left/joints (left) "
        "[env HANDMAP_HAND_SIDES' entry for this hand, else the hand's own side]",
    )
    parser.add_argument(
        "--primary",
        default=env("HANDMAP_PRIMARY"),
        help="primary hand, of that side [env HANDMAP_PRIMARY, else the side's built-in one: paradigmatic, "
        "paradigmatic_left]",
    )
    add_mode_argument(parser, "the mapping")
    parser.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE", help="override a mapping parameter"
    )
    parser.add_argument(
        "--max-rate",
        type=float,
        metavar="HZ",
        help="map at most HZ frames a second, chosen by their stamps [env HANDMAP_HAND_RATES' entry for this "
        "hand; every frame]",
    )
    add_cpu_latency_argument(parser)
    add_stale_argument(parser, "PH frame")
    parser.add_argument(
        "--ros2-keys",
        action=argparse.BooleanOptionalAction,
        default=(env("HANDMAP_ROS2_KEYS") or "off") == "on",
        help="also put each command as a ROS 2 sensor_msgs/JointState on rmw_zenoh's key expression, with its "
        "liveliness tokens, for ROS 2 nodes on rmw_zenoh (domain ROS_DOMAIN_ID) [env HANDMAP_ROS2_KEYS=on|off; off]",
    )
    parser.add_argument(
        "--ros2-keys-topic",
        default=env("HANDMAP_ROS2_KEYS_TOPIC") or None,
        metavar="TOPIC",
        help="the ROS 2 topic of --ros2-keys [env HANDMAP_ROS2_KEYS_TOPIC; /handmap/<hand>/joint_command]",
    )


def run(args: argparse.Namespace) -> int:
    from services.mapper.service import serve
    from shared.runtime.service import run_service

    return run_service(f"{NAME}-{args.hand}", args, serve)
