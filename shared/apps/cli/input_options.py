"""The keypoint-input options of `handmap run` and `handmap up`: the source's `--input` family, checked here up
front (a missing file, no mediapipe, no hand model fail before any process starts) and handed to the source as
compose variables (HANDMAP_INPUT, HANDMAP_INPUT_SIDE, HANDMAP_INPUT_RATE, HANDMAP_INPUT_FILTER,
HANDMAP_HAND_MODEL, HANDMAP_PINCH_CALIBRATION).

`--input` may be given once per hand with its side (`--input left=A.npz --input right=B.npz`, keypoint files):
`check_input_options` joins them into the one value the source takes (`left=A.npz;right=B.npz`), so that
`args.input` stays one string for what follows."""

from __future__ import annotations

import argparse
from pathlib import Path

from shared.core.errors import HandmapError

ROS2_PREFIX = "ros2:"  # `--input ros2:TOPIC`


def add_input_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("keypoint input", "a person's hand instead of the glove emulator")
    group.add_argument(
        "--input",
        action="append",
        metavar="FILE.npy|FILE.npz|SIDE=FILE|VIDEO|camera:N|zenoh|ros2:TOPIC",
        help="fit a person's hand keypoints from a file (one hand, or both: points (T, 2, 21, 3) with sides), a "
        "file per hand (--input left=A.npz --input right=B.npz), a video or a camera (MediaPipe: pip install -e "
        '".[video]"; two hands when both sides are driven), or from HandKeypoints other processes publish on '
        "ph/keypoints and ph/left/keypoints (zenoh); or take the PH's joints from a glove or tracker on ROS 2 "
        "(ros2:TOPIC, sensor_msgs/JointState: the ros2 service republishes them as ph/joints, no source runs)",
    )
    group.add_argument(
        "--input-side", choices=("left", "right"), help="the person's hand of a one-hand session [the PH's side]"
    )
    group.add_argument("--input-rate", type=float, metavar="HZ", help="rate of a keypoint file without fps [Hz]")
    group.add_argument("--hand-model", metavar="PATH", help="MediaPipe hand_landmarker.task [env HANDMAP_HAND_MODEL]")
    group.add_argument(
        "--filter",
        action=argparse.BooleanOptionalAction,
        help="One-Euro filter the keypoints [on for video and camera, off for files and zenoh]",
    )
    group.add_argument(
        "--pinch-calibration",
        metavar="FILE.npy|FILE.npz",
        help="keypoints of the person touching the thumb to each finger once: per-finger contact distances",
    )


def check_input_options(args: argparse.Namespace):
    """The parsed `--input` (an `InputSpec`, None without one), checked; paths made absolute, since the services
    run in the compose file's folder."""
    from shared.models.human.input_sources import check_input, join_inputs, parse_input

    if isinstance(args.input, list):
        args.input = join_inputs(args.input)
    keypoint_options = ("input_side", "input_rate", "hand_model", "filter", "pinch_calibration")
    if not args.input:
        for option in keypoint_options:
            if getattr(args, option) is not None:
                raise HandmapError(f"--{option.replace('_', '-')} needs --input")
        return None
    if args.input.startswith(ROS2_PREFIX):
        from shared.models.human.input_sources import InputSpec
        from shared.nodes.ros2_bridge import check_topic

        for option in keypoint_options:
            if getattr(args, option) is not None:
                raise HandmapError(f"--{option.replace('_', '-')} is for keypoint inputs, not --input {args.input}")
        topic = args.input.removeprefix(ROS2_PREFIX)
        return InputSpec("ros2", check_topic(topic, f"--input {args.input}: the topic"))
    spec = parse_input(args.input)
    files = spec.files
    if None not in files and files:  # one file per side
        args.input = ";".join(f"{side}={Path(path).resolve()}" for side, path in files.items())
        spec = parse_input(args.input)
    elif spec.kind in ("file", "video"):
        args.input = str(Path(spec.path).resolve())
        spec = parse_input(args.input)
    if args.hand_model:
        args.hand_model = str(Path(args.hand_model).resolve())
    check_input(spec, args.input_rate, args.hand_model)
    if args.pinch_calibration:
        from shared.models.human.keypoint_files import load_keypoints

        args.pinch_calibration = str(Path(args.pinch_calibration).resolve())
        load_keypoints(args.pinch_calibration)  # a file that does not load fails here, naming what is wrong
    return spec


def input_sides(spec, input_side: str | None, input_rate: float | None = None) -> tuple[str, ...]:
    """The person's hands an input gives, as the PH sides they can drive (left, right order): both for the glove
    emulator (no input), a video, a camera and `zenoh` (MediaPipe and outside trackers report a hand per side);
    a keypoint file's named sides, or the sides of a file per side; for a file of one unnamed hand, `--input-side`
    (default right: the hand MediaPipe's one-hand files and the recordings before two sides hold); the right PH
    alone for a glove's joints on ROS 2 (republished as ph/joints)."""
    from shared.core.sides import SIDES

    if spec is None or spec.kind in ("video", "camera", "zenoh"):
        return SIDES
    if spec.kind == "ros2":
        return ("right",)
    files = spec.files
    if None not in files:  # a file per side
        return tuple(side for side in SIDES if side in files)
    from shared.models.human.keypoint_files import load_hands

    named = load_hands(files[None], input_rate).sides
    return tuple(side for side in SIDES if side in named) if named else (input_side or "right",)


def ros2_input_services(spec) -> tuple[list[str], list[str]]:
    """(compose profiles to add, services to leave out) of an `--input ros2:TOPIC` (the ros2 service publishes the
    PH frames; no source runs); nothing for the other inputs."""
    if spec is None or spec.kind != "ros2":
        return [], []
    return ["ros2"], ["source"]


def input_settings(args: argparse.Namespace) -> dict[str, str]:
    """The compose variables of the given input options."""
    if args.input and args.input.startswith(ROS2_PREFIX):
        return {"HANDMAP_ROS2_INPUT_TOPIC": args.input.removeprefix(ROS2_PREFIX)}
    values = {
        "HANDMAP_INPUT": args.input,
        "HANDMAP_INPUT_SIDE": args.input_side,
        "HANDMAP_INPUT_RATE": args.input_rate,
        "HANDMAP_HAND_MODEL": args.hand_model,
        "HANDMAP_INPUT_FILTER": None if args.filter is None else ("on" if args.filter else "off"),
        "HANDMAP_PINCH_CALIBRATION": args.pinch_calibration,
    }
    return {k: str(v) for k, v in values.items() if v is not None}


def zenoh_hint(key: str, endpoint: str) -> str:
    """Where an outside tracker publishes for `--input zenoh`: the key and the router endpoint of this graph."""
    return (
        f"--input zenoh: publish HandKeypoints on {key} through the router at {endpoint} "
        "(an example client: services/source/README.md)"
    )
