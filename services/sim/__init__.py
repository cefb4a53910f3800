"""The target-hand simulator: PyBullet at a fixed physics rate, position control towards the newest command.

Physics runs on its own clock (default 1 kHz) whatever the command rate; each tick applies the newest command
if one arrived, then steps the physics (a command period's steps when the command rate is known). State (joints,
fingertip poses, per-finger contacts, and a receipt for every command received) is published at its own rate; the
receipts let any subscriber measure the command path without a probe.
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
from shared.wire.messages.transforms import TF_RATE_HZ

NAME = "sim"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    env = os.environ.get
    parser.add_argument("--hand", default=env("HANDMAP_HAND"), required=env("HANDMAP_HAND") is None, help="target hand")
    parser.add_argument("--physics-rate", type=float, default=1000.0, help="physics steps per second [%(default)s]")
    parser.add_argument("--state-rate", type=float, default=100.0, help="state messages per second [%(default)s]")
    parser.add_argument(
        "--command-rate",
        type=float,
        metavar="HZ",
        help="how often this hand's commands come: the loop then wakes once per command period and runs its "
        "physics steps back to back (the same steps, fewer wake-ups) [env HANDMAP_HAND_RATES' entry for this hand, "
        "else HANDMAP_RATE; unknown: it wakes at every physics step]",
    )
    parser.add_argument(
        "--tf-rate", type=float, default=TF_RATE_HZ, help="TF trees per second, at most the state rate [%(default)s]"
    )
    parser.add_argument(
        "--scenario",
        default=env("HANDMAP_SCENARIO", "tip_to_tip"),
        help="scenario whose object to place (sphere, cylinder; others have none) [env HANDMAP_SCENARIO]",
    )
    add_mode_argument(parser, "the mapping that drives the hand: where the cylinder's rod goes")
    parser.add_argument("--gui", action="store_true", help="open PyBullet's GUI (needs a display)")
    parser.add_argument("--position-gain", type=float, default=0.3, help="PyBullet position gain [%(default)s]")
    parser.add_argument("--velocity-gain", type=float, default=1.0, help="PyBullet velocity gain [%(default)s]")
    parser.add_argument(
        "--phase-lead-us",
        type=float,
        default=float(env("HANDMAP_PHASE_LEAD_US", "150")),
        help="tick this long after the commands' usual arrival (PhaseLock in shared/core/pacing.py); "
        "negative: the ticks keep the phase they start with [%(default)s, env HANDMAP_PHASE_LEAD_US]",
    )
    add_cpu_latency_argument(parser)
    add_stale_argument(parser, "command")


def run(args: argparse.Namespace) -> int:
    from services.sim.service import serve
    from shared.runtime.service import run_service

    return run_service(f"{NAME}-{args.hand}", args, serve)
