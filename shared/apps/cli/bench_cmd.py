"""`handmap bench ...`: benchmarks that print numbers."""

from __future__ import annotations

import argparse
import json

from shared.algorithms.mapping import MODES
from shared.runtime import cpu_latency


def register(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser("bench", help="benchmarks: mapper, pipeline, soak, fit, ros2, collisions, restart")
    bsub = bench.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    p = bsub.add_parser("mapper", help="map the tip-to-tip motion onto a hand: compute time and accuracy")
    p.add_argument("--hand", required=True, help="target hand name or folder")
    p.add_argument("--mode", choices=MODES, default="workspace")
    p.add_argument("--frames", type=int, default=5000, help="frames over the motion (default 5000)")
    p.add_argument(
        "--rate", type=float, help="stamp frames this many per second and apply the velocity limit (sets --frames)"
    )
    p.add_argument(
        "--no-collision-step",
        action="store_true",
        help="map without the collision step (collision_avoidance = false), to compare against",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_mapper)

    p = bsub.add_parser(
        "collisions",
        help="how often commands put a finger through another or the palm (exact URDF geometry), with and "
        "without the collision step",
    )
    p.add_argument("--hand", action="append", help="target hand (repeat; default allegro, dlr_hit2, ubhand4)")
    p.add_argument(
        "--input",
        action="append",
        help="tip_to_tip, random or a keypoint file (.npy/.npz) fitted to the PH (repeat; default tip_to_tip, random)",
    )
    p.add_argument("--mode", choices=MODES, default="workspace")
    p.add_argument("--rate", type=float, default=200.0, help="frames per second of the motions (default 200)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_collisions)

    p = bsub.add_parser(
        "pipeline",
        help="run the real graph at a fixed rate: per-stage latency, rates, drops, and the bare Zenoh floor",
    )
    p.add_argument("--hand", action="append", required=True, help="target hand (repeat for several hands)")
    p.add_argument("--rate", type=float, default=1000.0, help="source rate [Hz] (default 1000)")
    p.add_argument("--seconds", type=float, default=10.0, help="measured duration [s] (default 10)")
    p.add_argument("--mode", choices=MODES, default="workspace")
    p.add_argument("--scenario", default="tip_to_tip", help="source scenario (default tip_to_tip)")
    p.add_argument("--floor-seconds", type=float, help="duration of the floor measurement [s] (default ≤ 10)")
    p.add_argument(
        "--observers", action="store_true", help="run the recorder and the metrics logger too; report their load"
    )
    p.add_argument(
        "--cpu-latency-us",
        type=int,
        default=cpu_latency.DEFAULT_US,
        metavar="US",
        help="CPU wakeup latency the command path holds (see the services' option); negative: none "
        f"(default {cpu_latency.DEFAULT_US})",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_pipeline)

    p = bsub.add_parser(
        "soak",
        help="the whole graph (recorder, metrics) for minutes: drops, latency over time, rejections, memory",
    )
    p.add_argument("--minutes", type=float, default=10.0, help="measured duration [min] (default 10)")
    p.add_argument("--hand", action="append", help="target hand (repeatable; default allegro)")
    p.add_argument("--rate", type=float, default=1000.0, help="source rate [Hz] (default 1000)")
    p.add_argument("--mode", choices=MODES, default="workspace")
    p.add_argument("--window", type=float, default=30.0, help="latency window [s] (default 30)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_soak)

    p = bsub.add_parser(
        "fit", help="fit the paradigmatic hand to recorded keypoints or a video: time, residual, jitter, pinches"
    )
    p.add_argument("--input", required=True, help="keypoints (.npy, .npz) or a video file")
    p.add_argument("--input-rate", type=float, help="frame rate [Hz] of a keypoint file without fps or timestamps")
    p.add_argument("--input-side", choices=("left", "right"), default="right", help="the person's hand (default right)")
    p.add_argument(
        "--hand-model", help="MediaPipe hand_landmarker.task for video input (see shared/models/human/video.py)"
    )
    p.add_argument("--no-filter", action="store_true", help="fit the raw keypoints (default: One-Euro filtered)")
    p.add_argument("--repeats", type=int, default=3, help="passes over the clip for the timing (default 3)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_fit)

    p = bsub.add_parser(
        "ros2", help="the ROS 2 hop: commands on Zenoh → the ros2 service → a ROS 2 subscriber: latency, losses, CPU"
    )
    p.add_argument("--rate", type=float, action="append", help="command rate [Hz] (repeatable; default 500 and 1000)")
    p.add_argument("--seconds", type=float, default=20.0, help="measured duration per rate [s] (default 20)")
    p.add_argument(
        "--end-to-end",
        action="store_true",
        help="also a session per rate (source, mapper, simulator, ros2 service): end to end from the PH frame to "
        "the ROS 2 subscriber, beside the same frames' end to end to the simulator",
    )
    p.add_argument(
        "--rmw-zenoh",
        action="store_true",
        help="also the path without a bridge: the mapper's --ros2-keys → a Zenoh process standing in for an "
        "rmw_zenoh node, decoding the CDR (latency, losses, the mapper's CPU with and without)",
    )
    p.add_argument("--no-bridge", action="store_true", help="leave out the ros2 service's hop")
    p.add_argument(
        "--cpu-latency-us",
        type=int,
        default=cpu_latency.DEFAULT_US,
        metavar="US",
        help="CPU wakeup latency the ros2 service (and a session's command path) holds, as in `handmap run`; "
        f"negative: none (default {cpu_latency.DEFAULT_US})",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_ros2)

    p = bsub.add_parser(
        "restart",
        help="SIGKILL the live mapper (or ros2 service) of a running graph N times: the kill to the first command "
        "of the new process, p50/max, and where the time went",
    )
    p.add_argument("--service", choices=("mapper", "ros2"), default="mapper", help="what to kill (default mapper)")
    p.add_argument("--repeats", type=int, default=5, help="kills (default 5)")
    p.add_argument("--hand", default="allegro", help="target hand (default allegro)")
    p.add_argument("--rate", type=float, default=500.0, help="source rate [Hz] (default 500)")
    p.add_argument("--mode", choices=MODES, default="workspace")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_restart)


def cmd_restart(args: argparse.Namespace) -> int:
    import sys

    from shared.apps.bench.restart import run

    if args.repeats < 1 or not 0 < args.rate <= 2000:
        raise SystemExit("handmap bench restart: expected --repeats ≥ 1 and 0 < --rate ≤ 2000")
    out = run(
        args.service,
        args.repeats,
        args.hand,
        args.rate,
        args.mode,
        progress=lambda line: print(f"bench restart: {line}", file=sys.stderr, flush=True),
    )
    if args.json:
        print(json.dumps(out))
        return 0
    g = out["gap_ms"]
    print(f"{out['target']} SIGKILLed {out['repeats']}× at {out['rate_hz']:g} Hz ({out['mode']})", end="")
    print(f", load average {out['load_avg']}")
    print(f"  kill → first command of the new process ({out['where']}) [ms]: p50 {g['p50']:.0f}  max {g['max']:.0f}")
    print("  phase [ms after the kill]   p50      max")
    for phase, v in out["phases_ms"].items():
        print(f"    {phase:<22} {v['p50']:8.0f} {v['max']:8.0f}")
    if out["standby"]:
        cpu, uss, rss = (out["standby"][k] for k in ("cpu_percent", "uss_mb", "rss_mb"))
        print(f"  idle standby: CPU {cpu['p50']:.1f} % of a core, memory {uss['p50']:.0f} MB of its own", end="")
        print(f" ({rss['p50']:.0f} MB resident)")
    return 0


def cmd_ros2(args: argparse.Namespace) -> int:
    import sys

    from shared.apps.bench.ros2 import run

    rates = args.rate or [500.0, 1000.0]
    if not all(0 < r <= 2000 for r in rates) or not args.seconds > 0:
        raise SystemExit("handmap bench ros2: expected 0 < --rate ≤ 2000 and --seconds > 0")
    out = run(
        rates,
        args.seconds,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
        end_to_end=args.end_to_end,
        rmw_zenoh=args.rmw_zenoh,
        bridge=not args.no_bridge,
        cpu_latency_us=args.cpu_latency_us,
    )
    if args.json:
        print(json.dumps(out))
        return 0
    if out["runs"]:
        held = f"{args.cpu_latency_us} µs requested" if args.cpu_latency_us >= 0 else "not requested"
        print(
            f"ros2 hop ({out['hand']} commands: Zenoh publish → ros2 service → ROS 2 subscriber callback; "
            f"CPU wakeup latency {held})"
        )
        print("  rate [Hz]   p50 [µs]   p99 [µs]   max [µs]   published   lost   ros2 CPU [% of a core]")
    for r in out["runs"]:
        lat = r["latency_us"]
        print(
            f"  {r['rate_hz']:9g} {lat['p50']:10.0f} {lat['p99']:10.0f} {lat['max']:10.0f} {r['published']:11d} "
            f"{r['lost']:6d}   {r['ros2_cpu_percent']:.1f}"
        )
    if out.get("rmw_zenoh"):
        print(
            "rmw_zenoh's keys, no bridge (the mapper's --ros2-keys put → a Zenoh process standing in for an rmw_zenoh "
            "node, after rclpy's CDR decode)"
        )
        print("  rate [Hz]  p50 [µs]  p99 [µs]  max [µs]  received  lost  mapper CPU with / without [%] (commands/s)")
        for r in out["rmw_zenoh"]:
            lat = r["latency_us"]
            print(
                f"  {r['rate_hz']:9g} {lat['p50']:9.0f} {lat['p99']:9.0f} {lat['max']:9.0f} {r['received']:9d} "
                f"{r['lost']:5d}  {r['mapper_cpu_percent']:.1f} / {r['mapper_cpu_percent_without']:.1f} "
                f"({r['commands_hz']:.0f} / {r['commands_hz_without']:.0f})"
            )
    if out.get("end_to_end"):
        print("end to end from the PH frame [µs]   to ROS p50 / p99        to the simulator p50 / p99")
        for e in out["end_to_end"]:
            ros, sim = e["ros_end_to_end_us"], e["sim_end_to_end_us"]
            rate = e["rate_hz"]
            print(f"  {rate:9g} Hz {ros['p50']:14.0f} / {ros['p99']:<8.0f} {sim['p50']:16.0f} / {sim['p99']:.0f}")
    return 0


def cmd_soak(args: argparse.Namespace) -> int:
    from shared.apps.bench.soak import run

    if not args.minutes > 0 or not 0 < args.rate <= 2000 or not args.window > 0:
        raise SystemExit("handmap bench soak: expected --minutes > 0, 0 < --rate ≤ 2000 and --window > 0")
    out = run(args.hand or ["allegro"], args.minutes, args.rate, args.mode, args.window, progress=not args.json)
    if args.json:
        print(json.dumps(out))
        return 0
    from shared.algorithms.figures.overload import warning_line

    if line := warning_line(out["overload"]):
        print(line)
    print(f"soak {', '.join(out['hands'])} at {out['rate_hz']:g} Hz for {out['minutes']:g} min")
    print(f"  drops on reliable streams: {out['drops_reliable']}  (by stream: {out['drops_by_stream']})")
    print(f"  rejected inputs: {out['rejected']}   restarts: {out['restarts'] or 'none'}")
    o = out["overload"]
    for name, r in o["streams"].items():
        print(f"  {name:<24} requested {r['requested']:g} Hz, achieved {r['achieved']:.1f} Hz")
    print(f"  superseded PH frames: {o['superseded_frames']}; stale holds: {o['stale_holds']}", end="")
    print(f"; late source ticks: {o['late_source_ticks']}")
    print(f"  CPU [% of a core]: {', '.join(f'{n} {c:.0f} %' for n, c in out['cpu_percent'].items())}")
    e = out["latency_us"].get("end_to_end", {})
    print(f"  end to end over the run [µs]: p50 {e.get('p50', 0):.0f}  p99 {e.get('p99', 0):.0f}", end="")
    print(f"  max {e.get('max', 0):.0f}")
    print("  memory [MiB]        start      end   growth")
    for name, m in out["memory_mb"].items():
        print(f"    {name:<16} {m['start']:8.1f} {m['end']:8.1f} {m['growth_percent']:7.2f} %")
    return 0


def cmd_fit(args: argparse.Namespace) -> int:
    from shared.apps.bench.fit import run

    if args.repeats < 1:
        raise SystemExit("handmap bench fit: --repeats must be at least 1")
    out = run(args.input, args.input_rate, args.input_side, args.hand_model, not args.no_filter, args.repeats)
    if args.json:
        print(json.dumps(out))
        return 0
    f, r, j = out["fit_us"], out["residual_mm"], out["jitter"]
    print(f"{out['input']}: {out['frames']} frames at {out['rate_hz']:g} Hz, rejected {out['rejected'] or 'none'}")
    c = out["fit_cpu_us"]
    print(f"  fit per frame [µs]: median {f['median']:.0f}  p99 {f['p99']:.0f}", end="")
    print(f"  (load average {out['load_avg'][0]:.1f})")
    print(f"  fit CPU time per frame [µs]: median {c['median']:.0f}  p99 {c['p99']:.0f}")
    print(f"  residual [mm]: median {r['median']:.1f}  p99 {r['p99']:.1f}  max {r['max']:.1f}")
    print(f"  jitter on still stretches [mm]: raw {j['raw_mm']:.2f}  filtered {j['filtered_mm']:.2f}", end="")
    print(f"   filter lag {out['lag_ms']:.1f} ms")
    for finger, p in out["pinch"].items():
        print(f"  {finger:<7} thumb distance min [mm]: person {p['human_min_mm']:.1f}  PH {p['ph_min_mm']:.1f}")
    if "video" in out:
        v = out["video"]
        print(f"  MediaPipe: {v['detected']}/{v['frames']} frames with a hand, ", end="")
        print(f"{v['detect_ms']['median']:.1f} ms a frame")
    return 0


def cmd_mapper(args: argparse.Namespace) -> int:
    from shared.apps.bench.mapper import run

    if args.frames < 2:
        raise SystemExit("handmap bench mapper: --frames must be at least 2")
    if args.rate is not None and not 0 < args.rate <= 10000:
        raise SystemExit("handmap bench mapper: expected 0 < --rate ≤ 10000")
    out = run(args.hand, args.mode, args.frames, rate=args.rate, collision_step=not args.no_collision_step)
    if args.json:
        print(json.dumps(out))
        return 0
    c = out["compute_us"]
    step = "" if out["collision_step"] else " (no collision step)"
    print(f"{out['hand']} / {out['mode']}: {out['frames']} frames{step}")
    print(f"  compute per frame [µs]: median {c['median']:.1f}  p99 {c['p99']:.1f}  max {c['max']:.1f}")
    ik = out["ik_compute_us"]
    if ik is not None:
        n = out["ik_frames"]
        print(f"  the {n} IK frames [µs]: median {ik['median']:.1f}  p99 {ik['p99']:.1f}  max {ik['max']:.1f}")
    print(f"  contact gap while PH tips touch [mm]: {out['contact_gap_mm']}")
    print(f"  joint phase error max [rad]: {out['joint_phase_error_max_rad']:.3g}")
    print(f"  largest joint step between frames [rad]: {out['max_joint_step_rad']:.4f}")
    return 0


def cmd_collisions(args: argparse.Namespace) -> int:
    from shared.apps.bench.collisions import run

    if not 0 < args.rate <= 2000:
        raise SystemExit("handmap bench collisions: expected 0 < --rate ≤ 2000")
    out = run(args.hand or ["allegro", "dlr_hit2", "ubhand4"], args.input or ["tip_to_tip", "random"], args.rate,
              args.mode)  # fmt: skip
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"commands with a pair deeper than {out['depth_mm']:g} mm (URDF geometry), {out['mode']} mode")
    for hand, rows in out["hands"].items():
        m = rows["model"]
        print(f"{hand}: model {m['capsules']} capsules, {m['boxes']} boxes, {m['pairs']} pairs", end="")
        print(f"; left out at the zero pose: {', '.join(m['excluded_at_zero_pose']) or 'none'}")
        for name, row in rows.items():
            if name == "model":
                continue
            print(f"  {name} ({row['frames']} frames)")
            for key in ("without", "step"):
                r = row[key]
                p, d = r["deeper_percent"], r["deepest_mm"]
                line = f"    {key:<8} finger–finger {p['finger_finger']:5.1f} % (deepest {d['finger_finger']:5.1f} mm)"
                line += f"  finger–palm {p['finger_palm']:5.1f} % ({d['finger_palm']:5.1f} mm)  any {p['any']:5.1f} %"
                if key == "step":
                    line += f"  changed {r['changed_percent']:.1f} % (largest {r['largest_change_rad']:.3f} rad)"
                print(line)
    return 0


def cmd_pipeline(args: argparse.Namespace) -> int:
    from shared.apps.bench.pipeline import run

    if not 0 < args.rate <= 2000 or not args.seconds > 0:
        raise SystemExit("handmap bench pipeline: expected 0 < --rate ≤ 2000 and --seconds > 0")
    out = run(
        args.hand,
        args.rate,
        args.seconds,
        args.mode,
        args.scenario,
        args.floor_seconds,
        args.observers,
        args.cpu_latency_us,
    )
    if args.json:
        print(json.dumps(out))
        return 0
    from shared.algorithms.figures.overload import warning_line

    if line := warning_line(out["overload"]):
        print(line)
    f = out["floor_two_hop_us"]
    print(f"pipeline {', '.join(out['hands'])} at {out['rate_hz']:g} Hz for {out['seconds']:g} s")
    print("  latency [µs]            p50      p99")
    for stage, v in out["stages_us"].items():
        print(f"    {stage:<18} {v['p50']:8.0f} {v['p99']:8.0f}")
    print(f"    {'floor (2-hop relay)':<18} {f['p50']:8.0f} {f['p99']:8.0f}")
    e = out["end_to_end_us"]
    print(f"  end to end max {e['max']:.0f} µs; ratio_p50 (end to end / (floor + compute)): {out['ratio_p50']:.2f}")
    q = out["queueing"]
    print(
        f"  PH frames that waited for the mapper: {100 * q['share']:.1f} %; source_to_mapper of the others: "
        f"p50 {q['source_to_mapper_unqueued_us']['p50']:.0f} µs (superseded: {out['superseded_frames']})"
    )
    for stream, hz in out["achieved_hz"].items():
        print(f"  {stream:<24} {hz:8.1f} Hz")
    dropped = {s: n for s, n in out["drops_by_stream"].items() if n}
    print(f"  drops: {out['drops']}" + (f" ({', '.join(f'{s} {n}' for s, n in dropped.items())})" if dropped else ""))
    o = out["overload"]
    print(f"  stale holds: {o['stale_holds'] or 0}; late source ticks: {o['late_source_ticks']}")
    cpu = ", ".join(f"{name} {share:.0f} %" for name, share in out["cpu_percent"].items())
    print(f"  CPU [% of a core]: {cpu}; CPU wakeup latency: {out['cpu_latency']}")
    for name, counters in out.get("observers", {}).items():
        print(f"  {name}: {counters}")
    return 0
