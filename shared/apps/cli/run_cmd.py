"""`handmap run`: the main job — bring the graph up, run a scenario, stop cleanly, summarize.

The source starts paused and is started by a Control message once every service (recorder and metrics logger
included) holds its liveliness token, so the recording and the figures cover the whole scenario.

With `--input` (a person's hand keypoints instead of the glove emulator), a file or a video plays once, to its
end (the source's status says when), unless `--seconds` says otherwise; a camera or `zenoh` input runs for
`--seconds` (10 by default). The summary then has an `input` block (shared/nodes/figures/keypoint_input.py).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from collections.abc import Mapping
from datetime import UTC, datetime
from pathlib import Path

from shared import __version__
from shared.apps.cli.input_options import add_input_options, check_input_options, input_settings
from shared.apps.cli.up_cmd import (
    add_graph_arguments,
    add_hand_rate_argument,
    add_ros2_arguments,
    check_graph_options,
    graph_settings,
    hand_rate_settings,
    ros2_settings,
)
from shared.core.errors import HandmapError
from shared.core.hand_rates import hand_rates_from
from shared.wire.recording.folders import RUN_FILE

DEFAULT_HAND = "allegro"
DRAIN_S = 0.5  # after STOP: let the last frames reach the simulator, recorder and metrics
STATUS_ROUND_S = 1.5  # [s] at most, after the drain: a status round of the publishers (statuses are 1 Hz)
DEFAULT_SECONDS = 10.0
INPUT_GIVE_UP_FACTOR, INPUT_GIVE_UP_S = 4.0, 60.0  # [-], [s]: a played input that never reports its end


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scenario through the whole graph, record it, and summarize (the main job)",
        description="Bring up router, source, a mapper and a simulator per hand, the metrics logger and the "
        "recorder; run the scenario; stop everything; print the summary and the paths of the MCAP, .rrd and "
        "summary.json.",
    )
    add_graph_arguments(p, session_default="run", port_default="a free port")
    p.add_argument("--hand", action="append", help=f"target hand, by name or folder (repeatable) [{DEFAULT_HAND}]")
    p.add_argument("--mode", default="workspace", help="joint, cartesian, distance or workspace [%(default)s]")
    p.add_argument(
        "--scenario", default="tip_to_tip", help="tip_to_tip, sphere, cylinder, open_close, random [%(default)s]"
    )
    p.add_argument("--rate", type=float, default=500.0, help="source rate [Hz] [%(default)s]")
    p.add_argument(
        "--seconds", type=float, help=f"scenario duration [s] [{DEFAULT_SECONDS:g}; a file or video input: to its end]"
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
        "scenario": args.scenario,
        "rate_hz": args.rate,
        "seconds": args.seconds,
        "input": args.input and {"input": args.input, "side": args.input_side or "right", "filter": args.filter},
        "parameters": {
            h: resolve_parameters(load_hand(h).config.mapping, {"mode": args.mode}).as_dict() for h in args.hand
        },
        "handmap_version": __version__,
        "command": " ".join(["handmap", *sys.argv[1:]]),
    }


class Progress:
    """One line of progress from the services' status messages: time, frames, commands, written, rejected."""

    def __init__(self, graph, seconds: float, quiet: bool):
        from shared.wire.messages import ServiceStatus, decode
        from shared.wire.messages.status import ServiceStatuses

        self.status = ServiceStatuses()  # per service, summed over its incarnations (restarts)
        self.received: dict[str, float] = {}  # service -> when its last status arrived (monotonic)
        self.seconds, self.quiet = seconds, quiet
        self.tty = sys.stderr.isatty()
        self._last_counts = ""

        def on_status(sample) -> None:
            try:
                msg = decode(sample.payload.to_bytes(), ServiceStatus)
            except HandmapError:
                return
            self.status.add(msg)
            self.received[msg.service] = time.monotonic()

        self.sub = graph.session.declare_subscriber(graph.keys.status_all, on_status)

    def input_done(self) -> bool:
        """Whether the keypoint source has played its input to the end (its `input_done` counter)."""
        status = self.status.get("source")
        return status is not None and status.counters.get("input_done", 0) > 0

    def line(self, elapsed: float) -> str:
        return f"{min(elapsed, self.seconds):5.1f}/{self.seconds:g} s  {self.counts()}"

    def counts(self) -> str:
        frames = self.status.get("source")
        recorder = self.status.get("recorder")
        rejected = sum(sum(s.rejected.values()) for s in self.status.values())
        parts = []
        if frames:
            parts.append(f"{frames.counters.get('frames_published', 0)} frames")
        if recorder:
            parts.append(f"{recorder.counters.get('messages_written', 0)} recorded")
        parts.append(f"{rejected} rejected")
        return "  ".join(parts)

    def show(self, elapsed: float) -> None:
        if self.quiet:
            return
        if self.tty:
            print("\r" + self.line(elapsed), end="", file=sys.stderr, flush=True)
            return
        # Into a file or a pipe: a line when the counts change (they change once a second, with the statuses).
        counts = self.counts()
        if counts != self._last_counts:
            self._last_counts = counts
            print(self.line(elapsed), file=sys.stderr, flush=True)

    def wait_for_round(self, services: list[str], after: float, timeout: float) -> None:
        """Until each of `services` has sent a status after `after` (monotonic), at most `timeout` s: the
        publishers' counts once they have stopped publishing."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and any(self.received.get(s, 0.0) <= after for s in services):
            time.sleep(0.05)

    def close(self) -> None:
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

    args.hand = args.hand or [DEFAULT_HAND]
    check_graph_options(args.hand, args.mode, args.scenario, args.rate, args.seconds)
    spec = check_input_options(args)
    rates = hand_rate_settings(args.hand_rate, args.hand)
    ros2_profiles, ros2 = ros2_settings(args)
    args.hand_rates = hand_rates_from(rates)  # {hand name: Hz}
    until_done = spec is not None and spec.kind in ("file", "video") and args.seconds is None
    what = args.scenario
    expected_s = args.seconds or DEFAULT_SECONDS
    if spec is not None:
        from shared.models.human.input_sources import input_duration, input_rate

        args.rate = input_rate(spec, args.input_rate) or args.rate
        if until_done:
            expected_s = input_duration(spec, args.input_rate) or DEFAULT_SECONDS
        named = {"zenoh": "zenoh", "camera": spec.path.replace(":", "")}.get(spec.kind)
        what = f"input-{named or Path(spec.path).stem}"
    args.seconds = expected_s
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    names = "+".join(hand_id(load_config(h).name) for h in args.hand)
    out = (args.out or Path("recordings") / f"{stamp}_{names}_{what}").resolve()
    out.mkdir(parents=True, exist_ok=True)
    env = os.environ
    args.router_port = args.router_port or int(env.get("HANDMAP_ROUTER_PORT") or 0) or free_port()
    args.session = args.session or env.get("HANDMAP_SESSION") or "run"
    settings = graph_settings(args, scenario=args.scenario, rate=args.rate, mode=args.mode)
    settings.update({"HANDMAP_PAUSED": "1", "HANDMAP_OUT_DIR": str(out), **input_settings(args), **rates, **ros2})
    (out / RUN_FILE).write_text(json.dumps(_run_meta(args)))  # the recorder keeps it in the MCAP's metadata
    log_path = out / "services.log"
    log = log_path.open("w")
    lock = threading.Lock()

    def output(name: str, line: str) -> None:
        with lock:
            log.write(f"{name:<18}| {line}\n")

    source = f"{args.input} ({spec.kind})" if spec is not None else args.scenario
    print(
        f"handmap run: {', '.join(args.hand)} / {args.mode} / {source} at {args.rate:g} Hz, "
        f"{args.seconds:g} s{' (to the end of the input)' if until_done else ''} → {out}",
        file=sys.stderr,
        flush=True,
    )
    graph = Graph(compose_file=args.file, hands=args.hand, profiles=ros2_profiles, settings=settings, output=output)
    try:
        with graph:
            progress = Progress(graph, args.seconds, quiet=args.json)
            assert graph.session is not None  # (open while the graph is up)
            control = Outlet(graph.session, graph.keys.control, "run", latest_value=False)
            processes = {spec.name: psutil.Process(graph.supervisor.pid(spec.name)) for spec in graph.specs}
            cpu_start = cpu_seconds(processes)
            control.put(Control(action=Control.START, scenario=args.scenario))
            started = time.monotonic()
            if until_done:
                # To the input's end, as the source's status says (a video may track slower than it plays); if it
                # never says so (a source that died), give up well after the input's own duration.
                give_up = INPUT_GIVE_UP_FACTOR * args.seconds + INPUT_GIVE_UP_S
                while not progress.input_done() and (elapsed := time.monotonic() - started) < give_up:
                    progress.show(elapsed)
                    time.sleep(0.2)
            else:
                while (elapsed := time.monotonic() - started) < args.seconds:
                    progress.show(elapsed)
                    time.sleep(min(0.5, max(0.0, args.seconds - elapsed)))
            control.put(Control(action=Control.STOP))
            stopped = time.monotonic()
            cpu_end = cpu_seconds(processes)
            time.sleep(DRAIN_S)
            # The publishers' counts after their last message (a status round is 1 s): what the recording must hold.
            publishers = ["source", *(f"mapper-{hand_id(load_config(h).name)}" for h in args.hand)]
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
    add_overload(summary, args, progress.status, cpu_start, cpu_end, stopped - started, out / "session.mcap")
    if args.json:
        print(json.dumps(summary))
    else:
        print_summary(summary, args)
    if bad:
        print(f"handmap run: services exited non-zero: {bad} (see {log_path})", file=sys.stderr)
    return 1 if bad else 0


def add_overload(
    summary: dict, args, status: Mapping, cpu_start: dict, cpu_end: dict, seconds: float, mcap: Path
) -> None:
    """Into the summary: `overload` (shared/algorithms/figures/overload.py: streams below 95 % of their requested
    rate, the saturated process, CPU per process, superseded PH frames, stale holds, drops, late source ticks),
    `overloaded` (the streams), and `published` vs `recorded` message counts per stream."""
    from shared.algorithms.figures.overload import counters_by_hand, cpu_percent_between, overload_report
    from shared.apps.launch.compose import hand_id
    from shared.models.hands.registry import load_config
    from shared.wire.recording.reader import session_info

    names = {hand_id(load_config(h).name): load_config(h).name for h in args.hand}
    by_hand = lambda counter: {names.get(k, k): v for k, v in counters_by_hand(status, counter).items()}  # noqa: E731
    source = status.get("source")
    report = overload_report(
        summary["rates_hz"],
        cpu_percent_between(cpu_start, cpu_end, seconds),
        superseded=by_hand("superseded_frames"),
        stale_holds=by_hand("stale_holds"),
        drops=summary["drops_by_stream"],
        late_ticks=int(source.counters["late_ticks"]) if source and "late_ticks" in source.counters else None,
    )
    # Frames a hand's --hand-rate left unmapped: chosen, not lost, so beside the overload figures, not in them.
    report["decimated_frames"] = {h: n for h, n in by_hand("decimated_frames").items() if n}
    summary["overload"] = report
    summary["overloaded"] = report["overloaded"]
    published = {}
    if source and "frames_published" in source.counters:
        published["ph/joints"] = int(source.counters["frames_published"])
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


def print_summary(summary: dict, args: argparse.Namespace) -> None:
    from shared.algorithms.figures.overload import warning_line

    overload = summary.get("overload")
    if overload and (line := warning_line(overload)):
        print(line)
    lat = summary["latency_us"]
    print("latency [µs]            p50      p99      max")
    for stage, v in lat.items():
        print(f"  {stage:<18} {v['p50']:8.0f} {v['p99']:8.0f} {v['max']:8.0f}")
    print("streams                 requested  achieved  jitter p99 [µs]")
    for name, r in summary["rates_hz"].items():
        if name.startswith("status/"):
            continue
        req = f"{r['requested']:.0f}" if r["requested"] else "-"
        print(f"  {name:<22} {req:>9} {r['achieved']:9.1f}  {r['jitter_p99_us']:10.0f}")
    by_stream = ", ".join(f"{name} {n}" for name, n in summary["drops_by_stream"].items())
    print(f"drops {summary['drops']}{f' ({by_stream})' if by_stream else ''}   rejected {summary['rejected']}")
    frames = summary["rates_hz"].get("ph/joints", {}).get("messages", 0)
    print(f"PH frames {frames}")
    if overload:
        hands = sorted(set(overload["superseded_frames"]) | set(overload["stale_holds"]))
        decimated = overload.get("decimated_frames", {})
        held = ", ".join(
            f"{h}: {overload['superseded_frames'].get(h, 0)} superseded, "
            f"{overload['stale_holds'].get(h, 0)} stale holds"
            + (f", {decimated[h]} left to its --hand-rate" if decimated.get(h) else "")
            for h in hands
        )
        cpu = ", ".join(f"{n} {c:.0f} %" for n, c in overload["cpu_percent"].items())
        print(f"PH frames mapped per hand: {held or '-'}; late source ticks {overload['late_source_ticks']}")
        print(f"CPU [% of a core]: {cpu}")
    if summary.get("published"):
        recorded = summary.get("recorded", {})
        counts = ", ".join(f"{s} {n}/{recorded.get(s, 0)}" for s, n in summary["published"].items())
        print(f"published/recorded: {counts}")
    print("mapping quality      joint error at k = 1 [rad]   Cartesian error at k = 0 [-, of the open thumb-index gap]")
    for hand, fingers in summary["mapping"].items():
        for finger, v in fingers.items():
            j, c = v["joint_error_rad"], v["cartesian_error_norm"]
            joint = "none at k = 1" if j is None else f"{j:.3f}"
            cartesian = "none at k = 0" if c is None else f"{c:.3f}"
            print(f"  {hand + ' ' + finger:<18} {joint:>24}   {cartesian:>12}")
    print_tip_gaps(summary["mapping"])
    print_collisions(summary.get("collisions", {}))
    if "input" in summary:
        print_input(summary["input"])
    for name, path in summary["files"].items():
        print(f"{name:>8}: {path}")


def print_tip_gaps(mapping: dict) -> None:
    """The TH thumb–finger tip distances while the PH tips touch, commanded and simulated, per hand and finger."""

    def num(v) -> str:
        return "-" if v is None else f"{v:.1f}"

    rows = [(h, f, v) for h, fingers in mapping.items() for f, v in fingers.items() if v.get("ph_touch_frames")]
    if not rows:
        return
    print("tip to tip [mm]      PH touching  command min/mean  sim min/mean/max   (TH thumb-finger tip distance)")
    for hand, finger, v in rows:
        command = f"{num(v['gap_command_mm_min'])}/{num(v['gap_command_mm_mean'])}"
        sim = f"{num(v['gap_sim_mm_min'])}/{num(v['gap_sim_mm_mean'])}/{num(v['gap_sim_mm_max'])}"
        print(f"  {hand + ' ' + finger:<18} {v['ph_touch_frames']:>11}  {command:>16}  {sim:>16}")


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
        f"input {block['kind']}: {block['frames']} frames at {block['rate_hz']:.1f} Hz, {block['fitted']} fitted, "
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
