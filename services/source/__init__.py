"""The glove emulator: plays a primary-hand motion as HandJoints frames at a fixed rate on ph/joints.

Grasp scenarios (sphere, cylinder) close the hand until the simulator reports that a target finger touches the
object; that PH finger then stays where it is, as a human's would on a real object.
"""

from __future__ import annotations

import argparse
import os

from shared.runtime.service import add_common_arguments, add_cpu_latency_argument

NAME = "source"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    add_cpu_latency_argument(parser)
    env = os.environ.get
    parser.add_argument("--hand", default=env("HANDMAP_PRIMARY", "paradigmatic"), help="primary hand [%(default)s]")
    parser.add_argument(
        "--scenario",
        default=env("HANDMAP_SCENARIO", "tip_to_tip"),
        help="motion to play: tip_to_tip, sphere, cylinder, open_close, random [env HANDMAP_SCENARIO, %(default)s]",
    )
    parser.add_argument(
        "--rate", type=float, default=float(env("HANDMAP_RATE", "500")), help="frames per second [%(default)s]"
    )
    parser.add_argument("--noise", type=float, default=0.0, help="sensor noise, std of each joint [rad]")
    parser.add_argument("--seed", type=int, default=0, help="seed of the noise")
    parser.add_argument("--once", action="store_true", help="play the motion once and hold its last pose")
    parser.add_argument(
        "--paused",
        action="store_true",
        default=env("HANDMAP_PAUSED", "") not in ("", "0"),
        help="publish nothing until a START control message [env HANDMAP_PAUSED]",
    )
    add_replay_arguments(parser)


def add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--replay", metavar="FILE.mcap", help="republish this recording's PH stream instead")
    parser.add_argument("--speed", type=float, default=1.0, help="replay speed factor [%(default)s]")
    parser.add_argument("--loop", action="store_true", help="replay again from the start when the recording ends")


def run(args: argparse.Namespace) -> int:
    from services.source.service import serve
    from shared.runtime.service import run_service

    return run_service(NAME, args, serve)
