"""`handmap replay`, `handmap recover` and `handmap sessions list|show|export`: recorded sessions."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from shared.core.errors import HandmapError


def register(sub: argparse._SubParsersAction) -> None:
    from shared.runtime.service import add_common_arguments

    p = sub.add_parser(
        "replay",
        help="republish a recording's PH stream into a running graph, or --verify it offline",
        description="Republish FILE.mcap's primary-hand frames with their recorded timing (a running graph maps "
        "them again), or with --verify re-map every recorded frame offline and compare with the recorded commands.",
    )
    p.add_argument("replay_file", metavar="FILE.mcap", help="a recorded session")
    p.add_argument("--verify", action="store_true", help="re-map offline and compare with the recorded commands")
    p.add_argument("--json", action="store_true", help="with --verify: print one JSON object")
    p.add_argument("--speed", type=float, default=1.0, help="replay speed factor [%(default)s]")
    p.add_argument("--loop", action="store_true", help="replay again from the start when the recording ends")
    add_common_arguments(p)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("recover", help="rebuild a readable MCAP from one whose writer died")
    p.add_argument("broken", type=Path, metavar="BROKEN.mcap")
    p.add_argument("fixed", type=Path, metavar="FIXED.mcap")
    p.set_defaults(func=cmd_recover)

    p = sub.add_parser("sessions", help="recorded sessions: list, show, summary, export")
    ssub = p.add_subparsers(dest="sessions_command", metavar="COMMAND", required=True)
    q = ssub.add_parser("list", help="sessions under a folder (default recordings/)")
    q.add_argument("folder", nargs="?", type=Path, default=Path("recordings"))
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_list)
    q = ssub.add_parser("show", help="one session: hands, duration, streams, message counts, summary")
    q.add_argument("folder", type=Path, metavar="DIR", help="a session folder (or its session.mcap)")
    q.add_argument("--json", action="store_true")
    q.set_defaults(func=cmd_show)
    q = ssub.add_parser(
        "summary",
        help="one session's figures computed again from its MCAP alone (the metrics logger's, offline)",
    )
    q.add_argument("folder", type=Path, metavar="SESSION", help="a session folder (or its session.mcap)")
    q.set_defaults(func=cmd_summary)
    q = ssub.add_parser(
        "export",
        help="one session as a ROS 2 bag (rosbag2, MCAP storage, CDR)",
        description="Write SESSION's PH joints, each hand's commands and states (sensor_msgs/JointState) and its "
        "transforms (tf2_msgs/TFMessage on /tf) as a ROS 2 bag folder, with the recording's stamps and log times. "
        'Needs the ros2 extra (pip install -e ".[ros2]"), no ROS installation.',
    )
    q.add_argument("folder", type=Path, metavar="SESSION", help="a session folder (or its session.mcap)")
    q.add_argument("--ros2", type=Path, required=True, metavar="OUT", help="the bag folder to write (must not exist)")
    q.add_argument("--json", action="store_true", help="print what was written as one JSON object")
    q.set_defaults(func=cmd_export)


def cmd_replay(args: argparse.Namespace) -> int:
    if args.verify:
        from shared.apps.verify import verify

        path = Path(args.replay_file)
        if not path.is_file():
            raise HandmapError(f"{path}: no such file")
        out = verify(path)
        if args.json:
            print(json.dumps(out))
        else:
            print(f"{path}: {out['frames']} frames re-mapped, {out['mismatches']} mismatches")
            print(f"  largest difference {out['max_abs_diff_rad']:.3g} rad; {out['unmatched']} without a command")
            if len({h["side"] for h in out["hands"].values()}) > 1:  # (a hand a line where the sides differ)
                for hand, h in sorted(out["hands"].items()):
                    print(f"  {hand} ({h['side']} PH): {h['frames']} frames, {h['mismatches']} mismatches")
            if not out["stack"]["same"]:
                recorded = out["stack"]["recorded"] or "not named in the recording"
                print(f"  recorded on another numeric stack ({recorded}; here {out['stack']['current']}):")
                print(
                    f"  {out['rounding_differences']} frames differ by rounding only (≤ {out['tolerance_rad']:g} rad)"
                )
        return 0 if out["mismatches"] == 0 and out["frames"] > 0 else 1
    if args.json:
        raise HandmapError("--json goes with --verify (a replay into a running graph prints its log only)")
    if not Path(args.replay_file).is_file():
        raise HandmapError(f"{args.replay_file}: no such file")
    from shared.apps.cli.services_cmd import exec_service
    from shared.wire.transport.config import as_argv

    argv = ["--replay", args.replay_file, "--speed", str(args.speed), "--session", args.session]
    argv += ["--name", args.name or "replay", *(["--loop"] if args.loop else []), *as_argv(args)]
    exec_service("source", argv)
    return 0


def cmd_recover(args: argparse.Namespace) -> int:
    from shared.wire.recording.recover import recover

    out = recover(args.broken, args.fixed)
    state = "was complete already" if out.complete else "had no footer (its writer died)"
    print(f"{args.broken} {state}: {out.messages} messages on {out.channels} channels written to {args.fixed}")
    return 0


def cmd_summary(args: argparse.Namespace) -> int:
    from shared.apps.session_figures import session_figures

    print(json.dumps(session_figures(_session_file(args.folder)), indent=2))
    return 0


def _session_file(folder: Path) -> Path:
    path = folder / "session.mcap" if folder.is_dir() else folder
    if not path.is_file():
        raise HandmapError(f"{folder}: no session.mcap there")
    return path


def session_source(run: dict) -> str | None:
    """What drove a session's PH: its keypoint input ("input video clip.mp4", as `handmap run` labels it), else its
    scenario. Sessions recorded before the label existed: from their `input` settings."""
    if run.get("source"):
        return run["source"]
    given = (run.get("input") or {}).get("input")
    if not given:
        return run.get("scenario")
    from shared.models.human.input_sources import parse_input

    return parse_input(given).label


def _describe(folder: Path) -> dict:
    from shared.core.sides import SIDES
    from shared.wire.recording.reader import run_metadata, session_info
    from shared.wire.transport.keys import ph_key_side, th_stream

    path = _session_file(folder)
    info = session_info(path)
    run = run_metadata(info)
    hands = run.get("hands") or sorted({th[0] for t in info.channels if (th := th_stream(t))})
    # The PH sides: the run's, else the recorded PH streams' (a recording from before two sides: the right alone).
    recorded_sides = {found[0] for t in info.channels if (found := ph_key_side(t))}
    sides = run.get("sides") or [side for side in SIDES if side in recorded_sides] or ["right"]
    out = {
        "folder": str(path.parent),
        "hands": hands,
        "sides": sides,
        "scenario": run.get("scenario"),
        "source": session_source(run),
        "mode": run.get("mode"),
        **info.as_dict(),
    }
    summary = path.parent / "summary.json"
    if summary.is_file():
        out["summary"] = json.loads(summary.read_text())
    return out


def cmd_list(args: argparse.Namespace) -> int:
    if not args.folder.is_dir():
        raise HandmapError(f"{args.folder}: no such folder")
    rows = []
    for folder in sorted(p for p in args.folder.iterdir() if (p / "session.mcap").is_file()):
        try:
            d = _describe(folder)
            keep = ("folder", "hands", "sides", "scenario", "source", "duration_s", "messages")
            rows.append({k: d[k] for k in keep})
        except HandmapError as exc:
            rows.append({"folder": str(folder), "error": str(exc)})
    if args.json:
        print(json.dumps(rows))
        return 0
    for r in rows:
        if "error" in r:
            print(f"{r['folder']}: {r['error']}")
        else:
            hands = ",".join(r["hands"])
            sides = f"  sides {','.join(r['sides'])}" if r["sides"] != ["right"] else ""  # (one right PH: as always)
            source = r["source"] or "-"
            print(f"{r['folder']}  {hands}{sides}  {source}  {r['duration_s']:.1f} s  {r['messages']} messages")
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    d = _describe(args.folder)
    if args.json:
        print(json.dumps(d))
        return 0
    driven = f"scenario {d['scenario']}" if d["scenario"] == d["source"] else d["source"]
    sides = f"; PH sides {', '.join(d['sides'])}" if d["sides"] != ["right"] else ""
    print(f"{d['folder']}: hands {', '.join(d['hands'])}{sides}; {driven}; mode {d['mode']}")
    print(f"  {d['duration_s']:.2f} s, {d['messages']} messages")
    for topic, c in sorted(d["channels"].items()):
        print(f"  {topic:<48} {c['schema']:<26} {c['messages']:>8}")
    if "summary" in d:
        e2e = d["summary"].get("latency_us", {}).get("end_to_end", {})
        if e2e:
            print(f"  end to end latency [µs]: p50 {e2e['p50']:.0f}  p99 {e2e['p99']:.0f}  max {e2e['max']:.0f}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    path = _session_file(args.folder)
    try:
        from shared.wire.recording.ros2_bag import export_ros2_bag
    except ModuleNotFoundError as exc:
        if not (exc.name or "").startswith("rosbags"):
            raise
        raise HandmapError(
            'exporting a ROS 2 bag needs the rosbags package: pip install -e ".[ros2]" (or pip install rosbags)'
        ) from None
    out = export_ros2_bag(path, args.ros2)
    if args.json:
        print(json.dumps(out.as_dict()))
        return 0
    print(f"{path}: {out.messages} messages written to the ROS 2 bag {out.path}")
    for topic, n in sorted(out.topics.items()):
        print(f"  {topic:<40} {n:>8}")
    for topic, n in sorted(out.unnamed.items()):
        print(f"  warning: {n} messages on {topic} without joint names (the hand's names were not found)")
    return 0
