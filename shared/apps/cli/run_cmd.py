"""`handmap run`: the main job — bring the graph up, run a scenario, stop cleanly, summarize.

The source starts paused and is started by a Control message once every service (recorder and metrics logger
included) holds its liveliness token, so the recording and the figures cover the whole scenario.

A scenario plays once, to its end (its motion's length), unless `--seconds` says otherwise: longer repeats it,
through a smooth way back to its start (shared/models/human/motions.py `return_s`); the source stops publishing
after exactly that long and its status says so. With `--input` (a person's hand keypoints instead of the glove
emulator), a file or a video plays once, to its end (the source's status says when), unless `--seconds` says
otherwise; a camera or `zenoh` input runs for `--seconds` (10 by default). The summary then has an `input` block
(shared/nodes/figures/keypoint_input.py); a scenario's run a `scenario` block (what was played).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from collections import deque
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path

from shared import __version__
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
from shared.apps.cli.up_cmd import (
    add_graph_arguments,
    add_hand_rate_argument,
    add_ros2_arguments,
    check_graph_options,
    graph_settings,
    hand_rate_settings,
    robot_sims,
    ros2_settings,
    side_settings,
)
from shared.core.errors import HandmapError
from shared.core.hand_rates import hand_rates_from
from shared.wire.recording.folders import RUN_FILE

DEFAULT_HAND = "allegro"
DRAIN_S = 0.5  # after STOP: let the last frames reach the simulator, recorder and metrics
STATUS_ROUND_S = 1.5  # [s] at most, after the drain: a status round of the publishers (statuses are 1 Hz)
DEFAULT_SECONDS = 10.0
INPUT_GIVE_UP_FACTOR, INPUT_GIVE_UP_S = 4.0, 60.0  # [-], [s]: a played input that never reports its end
PROGRESS_EVERY_S = 5.0  # [s] between progress lines into a file or a pipe (a terminal's one line updates in place)
RATE_STATUSES = 4  # the source's statuses (1 Hz) the progress line's frame rate is taken over


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario through the whole graph, record it, and summarize (the main job)",
        description="Bring up router, source, a mapper and a simulator per hand, the metrics logger and the "
        "recorder; run the scenario; stop everything; print the summary and the paths of the MCAP, .rrd and "
        "summary.json.",
    )
    add_graph_arguments(p, session_default="run", port_default="a free port")
    p.add_argument("--hand", action="append", help=f"{HAND_HELP} [{DEFAULT_HAND}]")
    add_mirror_argument(p)
    p.add_argument("--mode", default="workspace", help="joint, cartesian, distance or workspace [%(default)s]")
    p.add_argument(
        "--scenario",
        action="append",
        metavar="[SIDE=]SCENARIO",
        help="tip_to_tip, sphere, cylinder, open_close, random, for both sides or per side: --scenario "
        "right=tip_to_tip --scenario left=open_close [tip_to_tip]",
    )
    p.add_argument("--rate", type=float, default=500.0, help="source rate [Hz] [%(default)s]")
    p.add_argument(
        "--seconds",
        type=float,
        help="how long to run [s]; longer than the scenario's motion repeats it, through a smooth way back to its "
        f"start [a scenario: its motion, once; a file or video input: to its end; camera, zenoh: {DEFAULT_SECONDS:g}]",
    )
    p.add_argument("--out", type=Path, help="session folder [recordings/<UTC time>_<hand>_<scenario>]")
    p.add_argument("--json", action="store_true", help="print the summary JSON instead of the readable summary")
    add_hand_rate_argument(p)
    add_input_options(p)
    add_ros2_arguments(p)
    p.set_defaults(func=run)


def _run_meta(args: argparse.Namespace) -> dict:
    from shared.algorithms.mapping import resolve_parameters
    from shared.models.hands import load_hand

    return {
        "hands": args.hand,
        "hand_rates_hz": dict(args.hand_rates),
        "mode": args.mode,
        "scenario": None if args.input else args.scenario,  # a keypoint session plays no scenario
        "sides": list(args.sides),  # the PH sides the session has
        "hand_sides": dict(args.hand_sides),  # the PH side each hand follows
        "source": args.source_label,  # what drove the PH: the scenario, or the input (`InputSpec.label`)
        "rate_hz": args.rate,  # None: the tracker's (camera, zenoh)
        "seconds": args.seconds,
        "input": args.input
        and {"input": args.input, "kind": args.input_kind, "side": args.input_side or "right", "filter": args.filter},
        "parameters": {
            h: resolve_parameters(load_hand(h).config.mapping, {"mode": args.mode}).as_dict() for h in args.hand
        },
        "handmap_version": __version__,
        "command": " ".join(["handmap", *sys.argv[1:]]),
    }


class Progress:
    """The run's progress from the services' status messages, in one line: time, PH frames and their rate,
    messages recorded, inputs rejected, time left. On a terminal the line updates in place; into a file or a
    pipe, a line every `PROGRESS_EVERY_S`. (The statuses come once a second per service, each at its own time:
    a line per status would repeat the others' counts.)"""

    def __init__(self, graph, seconds: float, quiet: bool, outside_input: str | None = None, tty: bool | None = None):
        """`outside_input`: the key an outside tracker publishes on (`--input zenoh`): said when it stays silent.
        `graph` None: statuses are given to `add` (tests)."""
        from shared.models.human.input_sources import QuietWatch
        from shared.wire.messages import ServiceStatus, decode
        from shared.wire.messages.status import ServiceStatuses

        self.status = ServiceStatuses()  # per service, summed over its incarnations (restarts)
        self.received: dict[str, float] = {}  # service -> when its last status arrived (monotonic)
        self.seconds, self.quiet = seconds, quiet
        self.tty = sys.stderr.isatty() if tty is None else tty
        self.outside_input = outside_input
        self.silence = QuietWatch(time.monotonic())
        self._frames: deque[tuple[float, int]] = deque(maxlen=RATE_STATUSES)  # (received, frames) of the source
        self._next_line_s = PROGRESS_EVERY_S

        def on_status(sample) -> None:
            try:
                msg = decode(sample.payload.to_bytes(), ServiceStatus)
            except HandmapError:
                return
            self.add(msg, time.monotonic())

        self.sub = None if graph is None else graph.session.declare_subscriber(graph.keys.status_all, on_status)

    def add(self, msg, now: float) -> None:
        """One ServiceStatus, received at `now` [s, monotonic]."""
        self.status.add(msg)
        self.received[msg.service] = now
        if msg.service == "source":
            self._frames.append((now, self._source_frames()))

    def _source_frames(self) -> int:
        """The source's PH frames, every side's (`frames_published`, the left's `frames_published_left`)."""
        source = self.status.get("source")
        counters = source.counters if source else {}
        return int(counters.get("frames_published", 0) + counters.get("frames_published_left", 0))

    def played_to_end(self) -> bool:
        """Whether the source has played what it was given to the end: a keypoint input (its `input_done`
        counter), a scenario for its `--play-seconds` (`scenario_done`)."""
        status = self.status.get("source")
        counters = status.counters if status is not None else {}
        return counters.get("input_done", 0) > 0 or counters.get("scenario_done", 0) > 0

    def frame_rate(self) -> float | None:
        """[Hz] the PH frames' rate over the source's last few statuses; None before two of them."""
        if len(self._frames) < 2:
            return None
        (t0, n0), (t1, n1) = self._frames[0], self._frames[-1]
        return (n1 - n0) / (t1 - t0) if t1 > t0 else None

    def line(self, elapsed: float) -> str:
        recorder = self.status.get("recorder")
        frames = self._source_frames()
        rate = self.frame_rate()
        recorded = int(recorder.counters.get("messages_written", 0)) if recorder else 0
        rejected = sum(sum(s.rejected.values()) for s in self.status.values())
        left = self.seconds - elapsed
        parts = [
            f"{elapsed:5.1f} s",
            f"{frames} frames" + (f" at {rate:.0f} Hz" if rate is not None else ""),
            f"{recorded} recorded",
            f"{rejected} rejected",
            f"{left:.0f} s left" if left > 0 else "finishing",
        ]
        return "  ".join(parts)

    def show(self, elapsed: float) -> None:
        self.warn_if_silent()
        if self.quiet:
            return
        if self.tty:
            print("\r" + self.line(elapsed) + "\x1b[K", end="", file=sys.stderr, flush=True)
        elif elapsed >= self._next_line_s:
            self._next_line_s = (elapsed // PROGRESS_EVERY_S + 1) * PROGRESS_EVERY_S
            print(self.line(elapsed), file=sys.stderr, flush=True)

    def warn_if_silent(self) -> None:
        """With an outside input: a line every few seconds while no HandKeypoints frame comes (from the source's
        `keypoint_frames` counter, in its 1 Hz status)."""
        if self.outside_input is None:
            return
        source = self.status.get("source")
        frames = int(source.counters.get("keypoint_frames", 0)) if source else 0
        silent = self.silence.update(frames, time.monotonic())
        if silent is not None:
            lead = "\r\x1b[K" if self.tty and not self.quiet else ""
            print(f"{lead}handmap run: no HandKeypoints on {self.outside_input} for {silent:.0f} s", file=sys.stderr)

    def wait_for_round(self, services: list[str], after: float, timeout: float) -> None:
        """Until each of `services` has sent a status after `after` (monotonic), at most `timeout` s: the
        publishers' counts once they have stopped publishing."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(self.received.get(s, 0.0) <= after for s in services):
            time.sleep(0.05)

    def close(self) -> None:
        if self.sub is not None:
            self.sub.undeclare()
        if self.tty and not self.quiet:
            print(file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    import psutil

    from shared.algorithms.figures.overload import cpu_seconds
    from shared.apps.launch.compose import hand_id
    from shared.apps.launch.graph import Graph
    from shared.apps.launch.supervisor import free_port
    from shared.models.hands.registry import load_config
    from shared.wire.messages import Control
    from shared.wire.transport.channels import Outlet

    args.hand, own = check_hand_sides(args.hand or [DEFAULT_HAND])
    spec = check_input_options(args)
    args.hand_sides = follow_sides(own, args.mirror, input_sides(spec, args.input_side, args.input_rate))
    args.sides = session_sides(args.hand_sides)
    if mirrored := sorted(h for h, side in args.hand_sides.items() if side != own[h]):
        followed = ", ".join(sorted({args.hand_sides[h] for h in mirrored}))
        print(f"handmap run: --mirror: {', '.join(mirrored)} follow the {followed} hand mirrored", file=sys.stderr)
    args.scenario = scenario_option(args.scenario) or "tip_to_tip"
    check_graph_options(args.hand, args.mode, args.scenario, args.rate, args.seconds)
    rates = hand_rate_settings(args.hand_rate, args.hand)
    ros2_profiles, ros2 = ros2_settings(args)
    input_profiles, input_left_out = ros2_input_services(spec)
    ros2_profiles = sorted({*ros2_profiles, *input_profiles})
    args.hand_rates = hand_rates_from(rates)  # {hand name: Hz}
    until_done = spec is None or (spec.kind in ("file", "video") and args.seconds is None)
    what = args.scenario.replace("=", "-").replace(",", "+")
    expected_s = args.seconds or DEFAULT_SECONDS
    scenario = None
    if spec is None:
        scenario = scenario_played(args.scenario, args.seconds, args.sides)
        expected_s = scenario["played_s"]
    else:
        from shared.models.human.input_sources import input_duration, input_rate

        args.rate = input_rate(spec, args.input_rate)  # None: the tracker's (camera, zenoh), known only as it comes
        if until_done:
            expected_s = input_duration(spec, args.input_rate) or DEFAULT_SECONDS
        named = {"zenoh": "zenoh", "camera": spec.path.replace(":", ""), "ros2": "ros2"}.get(spec.kind)
        what = f"input-{named or Path(spec.path).stem}"
    args.seconds = expected_s
    args.source_label = args.scenario if spec is None else spec.label
    args.input_kind = spec and spec.kind
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    names = "+".join(hand_id(load_config(h).name) for h in args.hand)
    out = (args.out or Path("recordings") / f"{stamp}_{names}_{what}").resolve()
    out.mkdir(parents=True, exist_ok=True)
    env = os.environ
    args.router_port = args.router_port or int(env.get("HANDMAP_ROUTER_PORT") or 0) or free_port()
    args.session = args.session or env.get("HANDMAP_SESSION") or "run"
    settings = graph_settings(args, scenario=args.scenario, rate=args.rate, mode=args.mode)
    settings.update({"HANDMAP_PAUSED": "1", "HANDMAP_OUT_DIR": str(out), **input_settings(args), **rates, **ros2})
    settings.update(side_settings(args.hand_sides))
    if scenario is not None:
        settings["HANDMAP_PLAY_SECONDS"] = repr(args.seconds)
    if args.rate is None:  # no rate to judge the PH stream by: the tracker sets it
        settings["HANDMAP_REQUESTED_RATE"] = "0"
    (out / RUN_FILE).write_text(json.dumps(_run_meta(args)))  # the recorder keeps it in the MCAP's metadata
    log_path = out / "services.log"
    log = log_path.open("w")
    lock = threading.Lock()

    def output(name: str, line: str) -> None:
        with lock:
            log.write(f"{name:<18}| {line}\n")

    source = describe_scenario(scenario) if scenario is not None else args.source_label
    to_the_end = " (to the end of the input)" if until_done and spec is not None else ""
    at = f"{args.rate:g} Hz" if args.rate else "the tracker's rate"
    print(
        f"handmap run: {', '.join(args.hand)} / {args.mode} / {source} at {at}, {args.seconds:g} s{to_the_end} → {out}",
        file=sys.stderr,
        flush=True,
    )
    graph = Graph(
        compose_file=args.file,
        hands=args.hand,
        profiles=ros2_profiles,
        settings=settings,
        output=output,
        without=[*robot_sims(args), *input_left_out],
    )
    try:
        with graph:
            outside = graph.keys.ph_keypoints if spec is not None and spec.kind == "zenoh" else None
            if outside is not None:
                print(f"handmap run: {zenoh_hint(outside, graph.router_address)}", file=sys.stderr, flush=True)
            progress = Progress(graph, args.seconds, quiet=args.json, outside_input=outside)
            assert graph.session is not None  # (open while the graph is up)
            control = Outlet(graph.session, graph.keys.control, "run", latest_value=False)
            processes = {spec.name: psutil.Process(graph.supervisor.pid(spec.name)) for spec in graph.specs}
            cpu_start = cpu_seconds(processes)
            control.put(Control(action=Control.START, scenario=args.scenario))
            started = time.monotonic()
            if until_done:
                # To the end, as the source's status says (a video may track slower than it plays, a loaded
                # machine tick late); if it never says so (a source that died), give up well after the expected
                # duration.
                give_up = INPUT_GIVE_UP_FACTOR * args.seconds + INPUT_GIVE_UP_S
                while not progress.played_to_end() and (elapsed := time.monotonic() - started) < give_up:
                    progress.show(elapsed)
                    time.sleep(0.2)
            else:
                while (elapsed := time.monotonic() - started) < args.seconds:
                    progress.show(elapsed)
                    time.sleep(min(0.5, max(0.0, args.seconds - elapsed)))
            # Played to its end, or stopped at its time: the stream's last stale hold is then the session's end.
            ended = progress.played_to_end() or not until_done
            control.put(Control(action=Control.STOP))
            stopped = time.monotonic()
            cpu_end = cpu_seconds(processes)
            time.sleep(DRAIN_S)
            # The publishers' counts after their last message (a status round is 1 s): what the recording must hold.
            frames_from = "ros2" if input_left_out else "source"
            publishers = [frames_from, *(f"mapper-{hand_id(load_config(h).name)}" for h in args.hand)]
            if "ros2" in ros2_profiles and frames_from != "ros2":  # (its round: it has had the time to forward)
                publishers.append("ros2")
            progress.wait_for_round(publishers, stopped + DRAIN_S / 2, STATUS_ROUND_S)
            progress.close()
    except KeyboardInterrupt:
        # The graph has stopped (the `with` closed it): what the recorder and the metrics logger wrote is there.
        written = ", ".join(str(p) for p in sorted(out.iterdir()) if p.suffix in (".mcap", ".rrd", ".json"))
        print(f"\nhandmap run: interrupted; written so far: {written or 'nothing'}", file=sys.stderr)
        return 130
    finally:
        log.close()
    bad = {n: c for n, c in graph.exit_codes.items() if c not in (0, None)}
    summary_path = out / "summary.json"
    if not summary_path.is_file():
        raise HandmapError(f"no summary was written (see {log_path}); exit codes {graph.exit_codes}")
    summary = json.loads(summary_path.read_text())
    summary["files"]["summary"] = str(summary_path)
    summary["files"]["log"] = str(log_path)
    add_overload(summary, args, progress.status, cpu_start, cpu_end, stopped - started, out / "session.mcap", ended)
    if scenario is not None:
        summary["scenario"] = scenario
        if (grasp := grasp_figures(summary, args)) is not None:
            summary["grasp"] = grasp
    if args.json:
        print(json.dumps(summary))
    else:
        print_summary(summary, args)
    if bad:
        print(f"handmap run: services exited non-zero: {bad} (see {log_path})", file=sys.stderr)
    if (empty := no_usable_frame(summary, args, spec)) is not None:
        print(f"handmap run: {empty} (see {log_path})", file=sys.stderr)
        return 1
    return 1 if bad else 0


def no_usable_frame(summary: dict, args: argparse.Namespace, spec) -> str | None:
    """Why the run mapped nothing, when it published no PH frame (a dead input, a silent tracker, a source that
    kept failing); None when it did."""
    if any(summary["rates_hz"].get(s, {}).get("messages", 0) for s in ("ph/joints", "ph/left/joints")):
        return None
    if spec is None:
        return "the source published no PH frame"
    block = summary.get("input")
    if not block or not block["frames"]:
        came = f"no HandKeypoints came on handmap/{args.session}/ph/keypoints" if spec.kind == "zenoh" else None
        return f"no usable frame: {came or f'--input {args.input} gave no keypoint frame'}"
    rejected = ", ".join(f"{n} {reason}" for reason, n in sorted(block["rejected"].items()))
    return (
        f"no usable frame: of {block['frames']} keypoint frames from --input {args.input}, {block['no_hand']} "
        f"without a hand{f', rejected {rejected}' if rejected else ''}, none fitted"
    )


def scenario_played(option: str, seconds: float | None, sides: tuple[str, ...] = ("right",)) -> dict:
    """What a scenario's run plays: the motion (`name`), its `length_s` [s], its way back `return_s` [s] when
    it repeats, the `played_s` [s] (`seconds`, else its length: once) and how many `repeats` that is. Sides with
    scenarios of their own (`--scenario right=A --scenario left=B`): `name` is the option, the figures the longest
    motion's (played once, the other repeats), and `sides` each side's {name, length_s, return_s, repeats}."""
    from shared.models.hands import load_hand
    from shared.models.human.motions import make_motion, return_s, times_played
    from shared.nodes.source import SourceConfig

    hand = load_hand(SourceConfig.hand)  # (the glove emulator's primary hand: the left one plays the same joints)
    chosen = scenarios_by_side(option)
    motions = {side: make_motion(chosen[side], hand) for side in sides}
    longest = max(motions.values(), key=lambda m: m.duration)
    played = seconds or longest.duration
    names = {chosen[side] for side in sides}
    out = {
        "name": names.pop() if len(names) == 1 else option,
        "length_s": longest.duration,
        "return_s": return_s(longest),
        "played_s": played,
        "repeats": times_played(longest, played),
    }
    if len({chosen[side] for side in sides}) > 1:
        out["sides"] = {
            side: {
                "name": chosen[side],
                "length_s": m.duration,
                "return_s": return_s(m),
                "repeats": times_played(m, played),
            }
            for side, m in motions.items()
        }
    return out


def grasp_figures(summary: dict, args: argparse.Namespace) -> dict | None:
    """Per hand, whether the scenario's object was grasped (`grasped`: every finger the grasp needs — the sphere
    all, the cylinder the thumb and the index, as the glove emulator's grasp rule stops them — on the object in one
    simulator state), with `at_once` (the most fingers on it in one state), `touched` (every finger that touched
    it) and `never` (those that did not); None for a scenario without an object."""
    from shared.models.hands.registry import load_config
    from shared.nodes.grasp import GRASP_RULES

    chosen = scenarios_by_side(args.scenario)
    out = {}
    for hand in args.hand:
        config = load_config(hand)
        rule = GRASP_RULES.get(chosen[args.hand_sides.get(config.name, config.side)])
        if rule is None:
            continue
        contacts = summary.get("object_contacts", {}).get(config.name, {"fingers": {}, "most_at_once": []})
        needed = rule.stopping or config.finger_names
        out[config.name] = {
            "grasped": all(f in contacts["most_at_once"] for f in needed),
            "needs": list(needed),
            "at_once": contacts["most_at_once"],
            "touched": list(contacts["fingers"]),
            "never": [f for f in config.finger_names if f not in contacts["fingers"]],
        }
    return out or None


def print_grasp(scenario: str, grasp: dict) -> None:
    """A line per hand: grasped or not, which fingers touched the object and when first."""
    for hand, g in grasp.items():
        together = ", ".join(g["at_once"]) or "none"
        verdict = "grasped" if g["grasped"] else f"no grasp (it needs {', '.join(g['needs'])} on it at once)"
        never = f"; never touched it: {', '.join(g['never'])}" if g["never"] else ""
        print(f"grasp of the {scenario}: {hand} {verdict}; on it at once: {together}{never}")


def describe_scenario(scenario: dict) -> str:
    """A scenario's run in words: "sphere (4 s, 1.5 s back to its start) 1.45 times"."""
    back = f", {scenario['return_s']:g} s back to its start" if scenario["return_s"] else ""
    times = scenario["repeats"]
    how = "once" if abs(times - 1) < 1e-9 else f"{times:.2f} times" if times > 1 else f"{100 * times:.0f} % of it"
    return f"{scenario['name']} ({scenario['length_s']:g} s{back}) {how}"


def add_overload(
    summary: dict,
    args,
    status: Mapping,
    cpu_start: dict,
    cpu_end: dict,
    seconds: float,
    mcap: Path,
    ended: bool = False,
) -> None:
    """Into the summary: `overload` (shared/algorithms/figures/overload.py: streams below 95 % of their requested
    rate, the saturated process, CPU per process, superseded PH frames, stale holds, drops, late source ticks),
    `overloaded` (the streams), and `published` vs `recorded` message counts per stream.

    `ended`: the session ended as it should (played to its end, or stopped at its time). Its PH frames then stop
    for good, and each mapper holds its last command, marked stale, until it is stopped: that hold is the
    session's end, not a fault, and goes to `stale_holds_at_end` instead of `stale_holds` (a hand whose command
    stream ends with held repeats, `rates_hz[...]["ends_held"]`)."""
    from shared.algorithms.figures.overload import counters_by_hand, cpu_percent_between, overload_report
    from shared.apps.launch.compose import hand_id
    from shared.models.hands.registry import load_config
    from shared.wire.recording.reader import session_info

    names = {hand_id(load_config(h).name): load_config(h).name for h in args.hand}
    by_hand = lambda counter: {names.get(k, k): v for k, v in counters_by_hand(status, counter).items()}  # noqa: E731
    source = status.get("source")
    rates = summary["rates_hz"]
    at_end = {
        hand: 1
        for hand, n in by_hand("stale_holds").items()
        if ended and n > 0 and rates.get(f"th/{hand}/command", {}).get("ends_held")
    }
    report = overload_report(
        rates,
        cpu_percent_between(cpu_start, cpu_end, seconds),
        superseded=by_hand("superseded_frames"),
        stale_holds={hand: n - at_end.get(hand, 0) for hand, n in by_hand("stale_holds").items()},
        drops=summary["drops_by_stream"],
        late_ticks=int(source.counters["late_ticks"]) if source and "late_ticks" in source.counters else None,
    )
    # Frames a hand's --hand-rate left unmapped: chosen, not lost, so beside the overload figures, not in them.
    report["decimated_frames"] = {h: n for h, n in by_hand("decimated_frames").items() if n}
    report["stale_holds_at_end"] = at_end
    summary["overload"] = report
    summary["overloaded"] = report["overloaded"]
    published = {}
    if source and "frames_published" in source.counters:
        published["ph/joints"] = int(source.counters["frames_published"])
    if source and "frames_published_left" in source.counters:
        published["ph/left/joints"] = int(source.counters["frames_published_left"])
    for hand, n in by_hand("commands_published").items():
        published[f"th/{hand}/command"] = n
    for hand, n in by_hand("mapping_published").items():
        published[f"th/{hand}/mapping"] = n
    summary["published"] = published
    try:
        channels = session_info(mcap).channels
    except HandmapError:
        channels = {}
    prefix = f"handmap/{args.session}/"
    summary["recorded"] = {t.removeprefix(prefix): c["messages"] for t, c in sorted(channels.items())}


# One line under each table of the readable summary: what its figures are, in which units (README: the summary).
KEYS = {
    "latency": "a command's way, from the simulators' receipts: source_to_mapper PH frame published → mapper got it; "
    "mapper_compute the mapping; mapper_overhead the rest until the command left; mapper_to_sim command → "
    "simulator; end_to_end PH frame (keypoint input: its capture) → simulator",
    "streams": "messages a second [Hz]; achieved over fresh messages (held repeats left out); jitter: p99 of |period "
    "− 1/requested| (no requested rate, '-': of the median period)",
    "counts": "drops: messages missing from a publisher's sequence; rejected: inputs a service refused (by reason in "
    "summary.json); superseded: PH frames a newer one replaced before they were mapped; stale holds: times no PH "
    "frame came for 50 ms and the mapper held its last command (the session's own end not counted)",
    "published": "published: the publisher's count in its last status; recorded: in session.mcap",
    "quality": "k: a finger's blend, 0 joint mapping, 1 Cartesian. Joint error: how far the TH finger's joints leave "
    "the joint map while it reaches its Cartesian target; Cartesian error: its thumb→tip vector against the PH's "
    "(scaled) while it follows the joint map, over the open thumb–index gap. Each is what the other phase gives up: "
    "large values are expected, not faults; n/a: the finger never had that k",
    "tips": "while the PH thumb and finger tips touch (< 0.1 mm): how many mapped frames, and the TH's thumb–finger "
    "tip distance of the command and of the simulation [mm] (0: the TH tips touch too)",
}


def print_key(name: str) -> None:
    print(f"  key: {KEYS[name]}")


def print_summary(summary: dict, args: argparse.Namespace) -> None:
    from shared.algorithms.figures.overload import warning_line

    overload = summary.get("overload")
    if overload and (line := warning_line(overload)):
        print(line)
    lat = summary["latency_us"]
    print("latency [µs]            p50      p99      max")
    for stage, v in lat.items():
        print(f"  {stage:<18} {v['p50']:8.0f} {v['p99']:8.0f} {v['max']:8.0f}")
    if lat:
        print_key("latency")
    print("streams [Hz]           requested  achieved  jitter p99 [µs]")
    for name, r in summary["rates_hz"].items():
        if name.startswith("status/"):
            continue
        req = f"{r['requested']:.0f}" if r["requested"] else "-"
        print(f"  {name:<22} {req:>9} {r['achieved']:9.1f}  {r['jitter_p99_us']:10.0f}")
    print_key("streams")
    by_stream = ", ".join(f"{name} {n}" for name, n in summary["drops_by_stream"].items())
    print(f"drops {summary['drops']}{f' ({by_stream})' if by_stream else ''}   rejected {summary['rejected']}")
    frames = summary["rates_hz"].get("ph/joints", {}).get("messages", 0)
    played = summary.get("scenario")
    rate = summary["rates_hz"].get("ph/joints", {}).get("requested")
    expected = f" ({played['played_s']:g} s at {rate:g} Hz)" if played and rate else ""
    print(f"PH frames {frames}{expected}")
    print_sides(summary.get("sides", {}))
    if overload:
        hands = sorted(set(overload["superseded_frames"]) | set(overload["stale_holds"]))
        decimated = overload.get("decimated_frames", {})
        held = ", ".join(
            f"{h}: {overload['superseded_frames'].get(h, 0)} superseded, "
            f"{overload['stale_holds'].get(h, 0)} stale holds"
            + (f", {decimated[h]} left to its --hand-rate" if decimated.get(h) else "")
            for h in hands
        )
        late = overload["late_source_ticks"]
        late_text = "" if late is None else f"; late source ticks {late}"  # (a keypoint source does not tick)
        print(f"PH frames mapped per hand: {held or '-'}{late_text}")
        cpu = ", ".join(f"{n} {c:.0f} %" for n, c in overload["cpu_percent"].items())
        print(f"CPU [% of a core]: {cpu}")
    print_key("counts")
    if summary.get("published"):
        print_published(summary)
    print_quality(summary["mapping"])
    print_tip_gaps(summary["mapping"])
    if "scenario" in summary:
        print(f"played: {describe_scenario(summary['scenario'])}, {summary['scenario']['played_s']:g} s")
    if "grasp" in summary:
        print_grasp(summary["scenario"]["name"], summary["grasp"])
    if "robot" in summary:
        print_robot(summary["robot"])
    print_collisions(summary.get("collisions", {}))
    if "input" in summary:
        print_input(summary["input"])
    for name, path in summary["files"].items():
        print(f"{name:>8}: {path}")


def print_sides(sides: dict) -> None:
    """A line per PH side of a two-side session: its stream, frames and rate, its hands, their end to end."""
    for side, block in sides.items():
        e2e = block["latency_us"].get("end_to_end")
        latency = f"; end to end p50 {e2e['p50']:.0f} µs, p99 {e2e['p99']:.0f}" if e2e else ""
        print(
            f"  {side} PH ({block['stream']}): {block['frames']} frames at {block['achieved_hz']:.1f} Hz, hands "
            f"{', '.join(block['hands']) or '-'}{latency}"
        )


def print_published(summary: dict) -> None:
    """Published against recorded, per stream, with why a pair differs: a publisher's status (once a second)
    comes before its last messages, and a mapper repeats its held command until it is stopped."""
    recorded, rates = summary.get("recorded", {}), summary["rates_hz"]
    counts, notes = [], []
    for stream, n in summary["published"].items():
        got = recorded.get(stream, 0)
        counts.append(f"{stream} {n}/{got}")
        if got > n:
            held = " (held repeats of the last command)" if rates.get(stream, {}).get("held") else ""
            notes.append(f"{stream}: {got - n} sent after its publisher's last status{held}")
        elif got < n:
            why = "latest-value: a newer one replaced it" if stream.endswith("/command") else "lost"
            notes.append(f"{stream}: {n - got} not recorded ({why})")
    print(f"published/recorded: {', '.join(counts)}")
    print_key("published")
    for note in notes:
        print(f"    {note}")


def print_quality(mapping: dict) -> None:
    """Per hand and finger, the mean joint error at k = 1 and Cartesian error at k = 0 (`Quality`)."""
    print("mapping quality      joint error at k = 1 [rad]   Cartesian error at k = 0 [-]")
    for hand, fingers in mapping.items():
        for finger, v in fingers.items():
            j, c = v["joint_error_rad"], v["cartesian_error_norm"]
            joint = "n/a" if j is None else f"{j:.3f}"
            cartesian = "n/a" if c is None else f"{c:.3f}"
            print(f"  {hand + ' ' + finger:<18} {joint:>24}   {cartesian:>26}")
    if mapping:
        print_key("quality")


def print_tip_gaps(mapping: dict) -> None:
    """The TH thumb–finger tip distances while the PH tips touch, commanded and simulated, per hand and finger."""

    def num(v) -> str:
        return "-" if v is None else f"{v:.1f}"

    rows = [(h, f, v) for h, fingers in mapping.items() for f, v in fingers.items() if v.get("ph_touch_frames")]
    if not rows:
        return
    print("tip to tip           PH touching [frames]  TH command min/mean [mm]  TH sim min/mean/max [mm]")
    for hand, finger, v in rows:
        command = f"{num(v['gap_command_mm_min'])}/{num(v['gap_command_mm_mean'])}"
        sim = f"{num(v['gap_sim_mm_min'])}/{num(v['gap_sim_mm_mean'])}/{num(v['gap_sim_mm_max'])}"
        print(f"  {hand + ' ' + finger:<18} {v['ph_touch_frames']:>20}  {command:>24}  {sim:>24}")
    print_key("tips")


def print_robot(block: dict) -> None:
    """The `robot` block (`--robot`): each robot's state rate and age, staleness, tracking and tip distances."""

    def num(v, spec: str = ".1f") -> str:
        return "-" if v is None else format(v, spec)

    for hand, r in block.items():
        age = r["age_us"] or {}
        stale = "never stale"
        if r["stale"]:
            stale = "went stale" + (" and is stale at the end" if r["stale_at_end"] else "")
        print(
            f"robot {hand} ({r['measured_by']}): {r['states']} states at {r['rate_hz']:.1f} Hz, age "
            f"{num(age.get('p50'), '.0f')} µs p50, {num(age.get('p99'), '.0f')} p99; {stale} "
            f"({r['stale_states']} stale states)"
        )
        t = r["tracking"]
        print(
            f"  tracking lag {num(t['lag_ms'])} ms; error RMS {num(t['error_rad']['rms_all'], '.4f')} rad "
            f"(at the lag {num(t['error_at_lag_rad']['rms_all'], '.4f')}), over {t['samples']} states"
        )
        worst = sorted((t["error_rad"]["max"] or {}).items(), key=lambda kv: -kv[1])[:3]
        if worst:
            print("  largest errors [rad]: " + ", ".join(f"{j} {v:.3f}" for j, v in worst))
        tips = ", ".join(f"{f} {num(v['min'])}/{num(v['mean'])}" for f, v in r["tips_mm"].items())
        print(f"  thumb-finger tips, measured [mm] min/mean: {tips}")


def print_collisions(collisions: dict) -> None:
    """Per hand: what the collision step changed, the closest approach it saw, the simulator's self-contacts."""
    if not collisions:
        return
    print("self-collision       step changed  largest [rad]  closest [mm]   sim in contact  deepest [mm]  pairs")
    for hand, v in collisions.items():
        mapper, sim = v.get("mapper"), v.get("sim")
        if mapper is None:
            step = f"{'step off':>12}  {'-':>13}  {'-':>12}"
        else:
            closest = "> 10" if mapper["closest_mm"] is None else f"{mapper['closest_mm']:.2f}"
            step = f"{mapper['changed_percent']:11.1f}%  {mapper['largest_change_rad']:13.3f}  {closest:>12}"
        if sim is None:
            contact = f"{'-':>14}  {'-':>12}  -"
        else:
            pairs = ", ".join(list(sim["pairs"])[:3]) or "-"
            contact = f"{sim['in_contact_percent']:13.1f}%  {sim['deepest_mm']:12.2f}  {pairs}"
        print(f"  {hand:<18} {step}   {contact}")


def print_input(block: dict) -> None:
    """The `input` block of a keypoint session, readable."""

    def num(v, spec: str = ".1f") -> str:
        return "-" if v is None else format(v, spec)

    fit, res = block["fit_us"], block["residual_mm"]
    rejected = ", ".join(f"{k} {n}" for k, n in sorted(block["rejected"].items())) or "none"
    print(
        f"input {block['kind'] or '(no frame fitted)'}: {block['frames']} frames at {block['rate_hz']:.1f} Hz, "
        f"{block['fitted']} fitted, "
        f"{block['no_hand']} without a hand, rejected {rejected}"
    )
    print(
        f"  fit {num(fit['median'], '.0f')} µs median, {num(fit['p99'], '.0f')} p99; residual {num(res['median'])} "
        f"mm median, {num(res['p99'])} p99, {num(res['max'])} max"
    )
    print("  pinch [mm]         person     PH  TH command  TH sim   (smallest thumb-finger tip distance)")
    for hand, fingers in block["pinch"].items():
        for finger, v in fingers.items():
            print(
                f"  {hand + ' ' + finger:<18} {num(v['human_min_mm']):>6} {num(v['ph_min_mm']):>6} "
                f"{num(v['th_command_min_mm']):>11} {num(v['th_sim_min_mm']):>7}"
            )
