"""The hand source: the glove emulator, or a person's hand keypoints fitted to the PH, as HandJoints on ph/joints.

Without `--input`, the glove emulator plays a primary-hand motion at a fixed rate. Grasp scenarios (sphere,
cylinder) close the hand until the simulator reports that a target finger touches the object; that PH finger then
stays where it is, as a human's would on a real object.

With `--input FILE.npy|FILE.npz|VIDEO|camera:N`, the source plays the keypoints (publishing them on ph/keypoints),
fits each frame to the PH and publishes the fit on ph/joints and ph/fit; with `--input zenoh` it fits the
HandKeypoints any other process publishes on ph/keypoints. With `--sides left,right` each of the person's hands
drives the PH of its side (the left's keys are ph/left/<kind>): from a two-hand keypoint file, a file per side
(`--input "left=A.npz;right=B.npz"`), a video or camera with both hands, or zenoh on both sides' keys.
"""

from __future__ import annotations

import argparse
import os

from shared.core.errors import ParameterError
from shared.core.sides import sides_of
from shared.runtime.service import add_common_arguments, add_cpu_latency_argument

NAME = "source"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    add_cpu_latency_argument(parser)
    env = os.environ.get
    parser.add_argument("--hand", default=env("HANDMAP_PRIMARY", "paradigmatic"), help="primary hand [%(default)s]")
    parser.add_argument(
        "--sides",
        type=parse_sides,
        default=parse_sides(env("HANDMAP_SIDES") or "right"),
        metavar="SIDE[,SIDE]",
        help="the primary hands this source drives, each on its own keys (ph/... the right's, ph/left/... the "
        "left's): right, left or left,right [env HANDMAP_SIDES, right]",
    )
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
        "--play-seconds",
        type=float,
        default=float(env("HANDMAP_PLAY_SECONDS") or 0) or None,
        metavar="S",
        help="after a start, play this long, then publish nothing more (the `scenario_done` counter says so); past "
        "the motion's end it repeats, through a smooth way back to its start [env HANDMAP_PLAY_SECONDS; until "
        "stopped]",
    )
    parser.add_argument(
        "--paused",
        action="store_true",
        default=env("HANDMAP_PAUSED", "") not in ("", "0"),
        help="publish nothing until a START control message [env HANDMAP_PAUSED]",
    )
    add_replay_arguments(parser)
    add_input_arguments(parser)


def parse_sides(value: str) -> tuple[str, ...]:
    """`right`, `left` or both, comma-separated, as a tuple in the order left, right; `argparse`'s error for
    anything else."""
    try:
        return sides_of(value)
    except ParameterError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_input_arguments(parser: argparse.ArgumentParser) -> None:
    """The keypoint input's options, shared with `handmap run` and `handmap up` (which pass them on as the
    environment variables named here)."""
    env = os.environ.get
    group = parser.add_argument_group("keypoint input", "a person's hand instead of the glove emulator")
    group.add_argument(
        "--input",
        default=env("HANDMAP_INPUT") or None,
        metavar="FILE.npy|FILE.npz|SIDE=FILE;SIDE=FILE|VIDEO|camera:N|zenoh",
        help="fit a person's hand keypoints from a file (one hand, or both with their sides), a file per side "
        "(left=A.npz;right=B.npz), a video or a camera (MediaPipe), or from HandKeypoints that other processes "
        "publish on ph/keypoints and ph/left/keypoints (zenoh) [env HANDMAP_INPUT]",
    )
    group.add_argument(
        "--input-side",
        choices=("left", "right"),
        default=env("HANDMAP_INPUT_SIDE") or None,
        help="the person's hand of a one-hand session, when it is not the PH's side (--sides): a left hand drives "
        "the right PH mirrored [env HANDMAP_INPUT_SIDE; the PH's side]",
    )
    group.add_argument(
        "--input-rate",
        type=float,
        default=float(env("HANDMAP_INPUT_RATE") or 0) or None,
        metavar="HZ",
        help="frame rate of a keypoint file without fps or timestamps (overrides its fps) [env HANDMAP_INPUT_RATE]",
    )
    group.add_argument(
        "--hand-model",
        default=env("HANDMAP_HAND_MODEL") or None,
        metavar="PATH",
        help="MediaPipe hand_landmarker.task for video and camera input [env HANDMAP_HAND_MODEL, else the user "
        "cache's models/hand_landmarker.task]",
    )
    filtered = {"1": True, "on": True, "0": False, "off": False}.get((env("HANDMAP_INPUT_FILTER") or "").lower())
    group.add_argument(
        "--filter",
        action=argparse.BooleanOptionalAction,
        default=filtered,
        help="One-Euro filter the keypoints before the fit [env HANDMAP_INPUT_FILTER on/off; default: on for "
        "video and camera, off for files and zenoh]",
    )
    group.add_argument("--filter-min-cutoff", type=float, default=1.0, metavar="HZ", help="One-Euro cutoff at rest")
    group.add_argument("--filter-beta", type=float, default=40.0, help="One-Euro speed coefficient [s/m]")
    group.add_argument(
        "--contact-mm",
        type=float,
        default=10.0,
        metavar="MM",
        help="a person's thumb-finger tip distance at or below this is a touch [mm] [%(default)s]",
    )
    group.add_argument(
        "--pinch-calibration",
        metavar="FILE.npy|FILE.npz",
        default=env("HANDMAP_PINCH_CALIBRATION") or None,
        help="keypoints of the person touching the thumb to each finger once: per-finger contact distances from "
        "it (a finger never pinched keeps --contact-mm) [env HANDMAP_PINCH_CALIBRATION]",
    )


def add_replay_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--replay", metavar="FILE.mcap", help="republish this recording's PH stream instead")
    parser.add_argument("--speed", type=float, default=1.0, help="replay speed factor [%(default)s]")
    parser.add_argument("--loop", action="store_true", help="replay again from the start when the recording ends")


def run(args: argparse.Namespace) -> int:
    from services.source.service import serve
    from shared.runtime.service import run_service

    return run_service(NAME, args, serve)
