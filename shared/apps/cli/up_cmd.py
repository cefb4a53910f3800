"""`handmap up`: the service graph of compose.yaml as local processes, until Ctrl-C (or --seconds)."""

from __future__ import annotations

import argparse
import os
import threading
from pathlib import Path

from shared.apps.cli.hand_sides import (
    HAND_HELP,
    add_mirror_argument,
    check_hand_sides,
    follow_sides,
    scenario_option,
    scenarios_by_side,
    session_sides,
)
from shared.apps.cli.input_options import (
    add_input_options,
    check_input_options,
    input_settings,
    input_sides,
    ros2_input_services,
    zenoh_hint,
)
from shared.core.sides import HAND_SIDES_ENV, format_hand_sides


def add_graph_arguments(
    parser: argparse.ArgumentParser, session_default: str = "default", port_default: str = "7447"
) -> None:
    """Options shared by the commands that bring the graph up (up, run); the defaults as the command applies them
    when neither the option nor its environment variable is set."""
    parser.add_argument("--file", type=Path, help="compose file [./compose.yaml, else the package's]")
    parser.add_argument("--session", help=f"session name [env HANDMAP_SESSION, else {session_default}]")
    parser.add_argument(
        "--router-port", type=int, help=f"router port on 127.0.0.1 [env HANDMAP_ROUTER_PORT, else {port_default}]"
    )


def add_hand_rate_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--hand-rate",
        action="append",
        default=[],
        metavar="HAND=HZ",
        help="map HAND at most HZ frames a second, chosen by their stamps (repeatable) [every frame]",
    )


def add_ros2_arguments(parser: argparse.ArgumentParser) -> None:
    """`--ros2` and its settings: the ros2 service (services/ros2/README.md) joins the graph."""
    group = parser.add_argument_group("ROS 2", "the session on ROS 2 as well (the ros2 service; needs rclpy)")
    group.add_argument("--ros2", action="store_true", help="add the ros2 service (compose profile ros2)")
    group.add_argument(
        "--ros2-command-type",
        action="append",
        default=[],
        metavar="HAND=TYPE",
        help="a hand's command message on ROS 2: joint_state, array or trajectory (repeatable) [joint_state]",
    )
    group.add_argument(
        "--ros2-topic",
        action="append",
        default=[],
        metavar="HAND=TOPIC",
        help="a hand's command topic (repeatable) [/handmap/<hand>/joint_command]",
    )
    group.add_argument(
        "--ros2-wait",
        type=float,
        metavar="S",
        help="the ros2 service waits up to S seconds for a ROS subscriber on each command topic before the session "
        "starts [0]",
    )
    group.add_argument(
        "--ros2-keys",
        action="store_true",
        help="the mappers also put each command as sensor_msgs/JointState on rmw_zenoh's key expressions, for ROS 2 "
        "nodes on rmw_zenoh on the same Zenoh network (no ros2 service needed; ROS_DOMAIN_ID applies)",
    )
    group.add_argument(
        "--robot",
        action="append",
        default=[],
        metavar="[HAND=]ros2[:TOPIC]",
        help="a real robot hand instead of HAND's simulator: its commands go out on ROS 2 and its measured joints "
        "(sensor_msgs/JointState on TOPIC, default /joint_states) come back as th/HAND/state (implies --ros2; "
        "repeatable; HAND may be left out with a single --hand)",
    )


def ros2_settings(args: argparse.Namespace) -> tuple[list[str], dict[str, str]]:
    """The compose profiles and variables of `--ros2` and its settings (which need `--ros2`)."""
    from shared.core.errors import HandmapError
    from shared.nodes.ros2_bridge import COMMAND_TYPES

    given = args.ros2_command_type or args.ros2_topic or args.ros2_wait is not None
    robots = robot_topics(args.robot, args.hand)
    keys = {"HANDMAP_ROS2_KEYS": "on"} if args.ros2_keys else {}  # the mappers' option: no ros2 service needed
    if not args.ros2 and not robots:
        if given:
            raise HandmapError("--ros2-command-type, --ros2-topic and --ros2-wait need --ros2")
        return [], keys
    for item in args.ros2_command_type:
        kind = item.rpartition("=")[2]
        if "=" not in item or kind not in COMMAND_TYPES:
            raise HandmapError(
                f"--ros2-command-type {item!r}: expected HAND=TYPE, TYPE one of {', '.join(COMMAND_TYPES)}"
            )
    settings = {
        "HANDMAP_ROS2_COMMAND_TYPES": ",".join(args.ros2_command_type),
        "HANDMAP_ROS2_TOPICS": ",".join(args.ros2_topic),
        **keys,
    }
    if args.ros2_wait is not None:
        settings["HANDMAP_ROS2_WAIT_SUBSCRIBERS"] = str(args.ros2_wait)
    if robots:
        settings["HANDMAP_ROS2_ROBOT_STATES"] = ",".join(f"{hand}={topic}" for hand, topic in robots.items())
    return ["ros2"], settings


def robot_topics(items: list[str], hands: list[str] | None) -> dict[str, str]:
    """`--robot [HAND=]ros2[:TOPIC]` items as {hand name: JointState topic}: HAND one of `hands` (it may be left
    out when there is one), each hand once, the topic a ROS 2 name."""
    from shared.core.errors import HandmapError
    from shared.models.hands.registry import load_config
    from shared.nodes.ros2_bridge import check_topic
    from shared.nodes.ros2_inputs import DEFAULT_STATE_TOPIC

    names = {load_config(h).name for h in hands or []}
    robots: dict[str, str] = {}
    for item in items:
        hand, sep, value = item.rpartition("=")
        kind, _, topic = value.partition(":")
        if kind != "ros2":
            raise HandmapError(
                f"--robot {item!r}: expected [HAND=]ros2[:TOPIC], e.g. ros2 or allegro=ros2:/joint_states"
            )
        if not sep:
            if len(names) != 1:
                raise HandmapError(f"--robot {item!r}: with {len(names)} hands, say which: HAND=ros2[:TOPIC]")
            (name,) = names
        else:
            name = load_config(hand.strip()).name
            if name not in names:
                raise HandmapError(f"--robot {item!r}: {hand} is not one of the hands {sorted(names)}")
        if name in robots:
            raise HandmapError(f"--robot: hand {name!r} is given twice")
        robots[name] = check_topic(topic or DEFAULT_STATE_TOPIC, f"--robot {item!r}: topic")
    return robots


def robot_sims(args: argparse.Namespace) -> list[str]:
    """The simulators `--robot` replaces (`sim-<hand id>`): a robot's state takes their place."""
    from shared.apps.launch.compose import hand_id

    return [f"sim-{hand_id(hand)}" for hand in robot_topics(args.robot, args.hand)]


def hand_rate_settings(items: list[str], hands: list[str] | None) -> dict[str, str]:
    """`--hand-rate` items (none given: HANDMAP_HAND_RATES's, which the services would see anyway) as the
    graph's HANDMAP_HAND_RATES, keyed by the hands' config names; each hand must be a target hand and, when
    `hands` are given, one of them."""
    from shared.core.errors import HandmapError
    from shared.core.hand_rates import HAND_RATES_ENV, format_hand_rates, parse_hand_rates
    from shared.models.hands.registry import load_config

    where = "--hand-rate" if items else HAND_RATES_ENV
    rates = parse_hand_rates(items or os.environ.get(HAND_RATES_ENV, "").split(","), where)
    if not rates:
        return {}
    running = None if hands is None else {load_config(h).name for h in hands}
    named = {}
    for hand, rate in rates.items():
        name = load_config(hand).name
        if running is not None and name not in running:
            raise HandmapError(f"{where} {hand}={rate:g}: {hand} is not one of the --hand options")
        named[name] = rate
    return {HAND_RATES_ENV: format_hand_rates(named)}


def side_settings(follows: dict[str, str]) -> dict[str, str]:
    """The graph's HANDMAP_SIDES (the PH sides the source drives) and HANDMAP_HAND_SIDES (the side each hand's
    mapper follows); none where no hand was given (compose's default hands follow the right PH)."""
    if not follows:
        return {}
    return {"HANDMAP_SIDES": ",".join(session_sides(follows)), HAND_SIDES_ENV: format_hand_sides(follows)}


def check_graph_options(
    hands: list[str] | None, mode: str | None, scenario: str | None, rate: float | None, seconds: float | None
) -> None:
    """The graph's options, checked before anything starts (a bad one would only show as a service that exits
    while the others start); None: not given, the default applies."""
    from shared.algorithms.mapping.parameters import MODES
    from shared.core.errors import HandmapError
    from shared.models.hands import load_hand

    if mode is not None and mode not in MODES:
        raise HandmapError(f"--mode {mode!r}: expected one of {', '.join(MODES)}")
    if scenario is not None:
        scenarios_by_side(scenario)
    if rate is not None and not 0 < rate <= 2000:
        raise HandmapError(f"--rate {rate}: expected 0 < rate ≤ 2000 Hz")
    if seconds is not None and not seconds > 0:
        raise HandmapError(f"--seconds {seconds}: expected a positive duration")
    named: dict[str, str] = {}
    for hand in hands or []:
        kin = load_hand(hand)  # by name (built-in or on HANDMAP_HANDS_PATH) or by path
        if kin.config.role != "target":
            raise HandmapError(f"--hand {hand}: not a target hand")
        if named.setdefault(kin.name, hand) != hand:
            raise HandmapError(
                f"--hand {named[kin.name]} and --hand {hand} are both named {kin.name!r} (hand.toml `name`): their "
                "services would share one command stream; give one of them another name"
            )


def graph_settings(args: argparse.Namespace, **more: object) -> dict[str, str]:
    """Compose interpolation variables from the options that were given."""
    values = {
        "HANDMAP_SESSION": getattr(args, "session", None),
        "HANDMAP_ROUTER_PORT": getattr(args, "router_port", None),
        **{f"HANDMAP_{k.upper()}": v for k, v in more.items()},
    }
    return {k: str(v) for k, v in values.items() if v is not None}


def register(sub: argparse._SubParsersAction) -> None:
    parser = sub.add_parser(
        "up",
        help="run the service graph locally (from compose.yaml)",
        description="Start compose.yaml's services as local processes on loopback; Ctrl-C stops them.",
    )
    add_graph_arguments(parser)
    parser.add_argument("services", nargs="*", metavar="SERVICE", help="only these services (and their dependencies)")
    parser.add_argument("--hand", action="append", help=f"{HAND_HELP} [compose default: allegro]")
    add_mirror_argument(parser)
    parser.add_argument("--profile", action="append", help="compose profiles to enable, e.g. all-hands")
    parser.add_argument(
        "--scenario",
        action="append",
        metavar="[SIDE=]SCENARIO",
        help="source scenario, for both sides or per side: right=tip_to_tip, left=open_close (repeatable) "
        "[env HANDMAP_SCENARIO, tip_to_tip]",
    )
    parser.add_argument("--rate", type=float, help="source rate [Hz] [env HANDMAP_RATE, 500]")
    parser.add_argument("--mode", help="mapping mode [env HANDMAP_MODE, workspace]")
    parser.add_argument("--seconds", type=float, help="stop after this long (default: until Ctrl-C)")
    add_hand_rate_argument(parser)
    add_input_options(parser)
    add_ros2_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shared.apps.launch.graph import Graph
    from shared.runtime.signals import stop_on_signals
    from shared.wire.recording.folders import session_folder

    args.hand, own = check_hand_sides(args.hand)
    spec = check_input_options(args)
    follows = follow_sides(own, args.mirror, input_sides(spec, args.input_side, args.input_rate))
    args.scenario = scenario_option(args.scenario)
    check_graph_options(args.hand, args.mode, args.scenario, args.rate, args.seconds)
    input_profiles, input_left_out = ros2_input_services(spec)
    settings = graph_settings(args, scenario=args.scenario, rate=args.rate, mode=args.mode)
    settings.update(input_settings(args))
    settings.update(side_settings(follows))
    settings.update(hand_rate_settings(args.hand_rate, args.hand))
    ros2_profiles, ros2 = ros2_settings(args)
    settings.update(ros2)
    if not os.environ.get("HANDMAP_OUT_DIR"):
        # One folder for the session, chosen once: the recorder and the metrics logger, each picking its own
        # from the time it starts, could pick two.
        session = settings.get("HANDMAP_SESSION") or os.environ.get("HANDMAP_SESSION") or "default"
        settings["HANDMAP_OUT_DIR"] = str(session_folder(session).resolve())
    stop = threading.Event()
    stop_on_signals(stop)
    graph = Graph(
        compose_file=args.file,
        hands=args.hand,
        profiles=sorted({*(args.profile or []), *ros2_profiles, *input_profiles}),
        services=args.services,
        settings=settings,
        without=[*robot_sims(args), *input_left_out],
    )
    with graph:
        names = ", ".join(s.name for s in graph.specs)
        out = settings.get("HANDMAP_OUT_DIR") or os.environ["HANDMAP_OUT_DIR"]
        print(f"handmap up: {names} running (session {graph.keys.session}); Ctrl-C stops", flush=True)
        print(f"handmap up: recording to {out}", flush=True)
        if spec is not None and spec.kind == "zenoh":
            print(f"handmap up: {zenoh_hint(graph.keys.ph_keypoints, graph.router_address)}", flush=True)
        stop.wait(args.seconds)
    codes = graph.exit_codes
    bad = {n: c for n, c in codes.items() if c not in (0, None)}
    print(f"handmap up: stopped ({'all exited 0' if not bad else f'non-zero exits: {bad}'})", flush=True)
    return 0 if not bad else 1
