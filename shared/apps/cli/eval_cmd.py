"""`handmap eval`: run the paper's experiments on the target hands and mappings, write results.json and report.md."""

from __future__ import annotations

import argparse
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

from shared.core.errors import HandmapError

DEFAULT_OUT = Path("recordings") / "eval"


def _by_name(hand: str) -> str:
    """The name a hand is evaluated under. A hand given by path (not found by that name) is made findable by its
    hand.toml name, for this process and its workers: a link to its folder in a private folder put first on
    HANDMAP_HANDS_PATH. The results and the report then name it as every built-in hand is named."""
    import atexit
    import os
    import shutil
    import tempfile

    from shared.apps.launch.compose import hand_location
    from shared.models.hands.registry import HANDS_PATH_ENV, load_config

    location = hand_location(hand)
    if not Path(location).is_absolute():
        return location  # found by name
    name = load_config(location).name
    global _LINKS
    if _LINKS is None:
        _LINKS = tempfile.mkdtemp(prefix="handmap-eval-hands-")
        atexit.register(shutil.rmtree, _LINKS, True)
        os.environ[HANDS_PATH_ENV] = os.pathsep.join(p for p in (_LINKS, os.environ.get(HANDS_PATH_ENV)) if p)
    link = Path(_LINKS) / name
    if link.exists() and link.resolve() != Path(location):
        raise HandmapError(f"--hands: two hands named {name!r} ({link.resolve()}, {location})")
    if not link.exists():
        link.symlink_to(location, target_is_directory=True)
    return name


_LINKS: str | None = None


def _names(values: list[str] | None) -> tuple[str, ...] | None:
    """Repeated or comma-separated names, in order, without duplicates; None when not given."""
    if values is None:
        return None
    names = [n.strip() for v in values for n in v.split(",") if n.strip()]
    return tuple(dict.fromkeys(names))


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "eval",
        help="run the paper's experiments (tip-to-tip, sphere, cylinder) on hands × mappings; write a report",
        description="Map the primary hand's tip-to-tip, sphere and cylinder motions onto each target hand with each "
        "mapping, in lock-step with the simulator, and write results.json, report.md and PNG figures. "
        "Names may be repeated or comma-separated.",
    )
    p.add_argument("--hands", nargs="+", metavar="HAND", help="target hands [three_finger allegro dlr_hit2 ubhand4]")
    p.add_argument("--mappings", nargs="+", metavar="MAPPING", help="distance workspace joint cartesian [all four]")
    p.add_argument("--experiments", nargs="+", metavar="EXP", help="tip_to_tip sphere cylinder [all three]")
    p.add_argument("--out", type=Path, help=f"output folder [{DEFAULT_OUT}/<UTC time>]")
    p.add_argument("--json", action="store_true", help="print results.json on stdout instead of the summary")
    p.add_argument(
        "--sweep",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="sensitivity sweep of r_in, r_out (distance) and s (workspace) on allegro, or the first hand "
        "[on for the full run, off when hands, mappings or experiments are chosen]",
    )
    p.add_argument(
        "--collision-compare",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="run tip-to-tip once more per hand and mapping with the collision step off and report its effect "
        "(about a third more run time) [on]",
    )
    p.add_argument("--jobs", type=int, default=2, help="worker processes [%(default)s]")
    p.add_argument("--rate", type=float, default=200.0, help="PH frames per second of motion time [%(default)s]")
    p.add_argument(
        "--physics-rate",
        type=float,
        default=400.0,
        help="simulator steps per second, a multiple of --rate (the sim service: 1000) [%(default)s]",
    )
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from shared.apps.evaluation import report
    from shared.apps.evaluation.results import build_results, write_results
    from shared.apps.evaluation.runner import EXPERIMENTS, RunSettings
    from shared.apps.evaluation.suite import HANDS, MAPPINGS, SWEEP_HAND, EvalConfig, Progress, check_config, evaluate

    started = time.perf_counter()
    hands, mappings, experiments = _names(args.hands), _names(args.mappings), _names(args.experiments)
    full = hands is None and mappings is None and experiments is None
    target_hands = [_by_name(h) for h in hands or HANDS]
    sweep = full if args.sweep is None else args.sweep
    try:
        settings = RunSettings(frame_rate=args.rate, physics_rate=args.physics_rate)
    except HandmapError as exc:
        raise HandmapError(f"--rate {args.rate:g} --physics-rate {args.physics_rate:g}: {exc}") from None
    config = EvalConfig(
        hands=target_hands,
        mappings=mappings or MAPPINGS,
        experiments=experiments or EXPERIMENTS,
        settings=settings,
        sweep=sweep,
        sweep_hand=SWEEP_HAND if SWEEP_HAND in target_hands else target_hands[0],
        jobs=args.jobs,
        collision_compare=args.collision_compare,
    )
    check_config(config)  # bad names fail here, before any folder is made
    out = args.out or DEFAULT_OUT / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    out.mkdir(parents=True, exist_ok=True)
    raw = evaluate(config, Progress(0, quiet=args.quiet), figures=str(out.resolve()))
    results = build_results(config, raw, " ".join(["handmap", *sys.argv[1:]]))
    figures_started = time.perf_counter()
    figures = report.write_figures(results, raw, out)
    results["timing"]["figures_s"] = time.perf_counter() - figures_started
    results["timing"]["total_s"] = time.perf_counter() - started
    report.write_report(results, figures, out, report.hand_figure_objects(raw))
    write_results(results, out / "results.json")
    total = time.perf_counter() - started
    if args.json:
        print((out / "results.json").read_text(), end="")
        print(f"handmap eval: wall time {total:.1f} s", file=sys.stderr)
        return 0
    header, rows = report.summary_header(results), report.summary_rows(results)
    widths = [max(len(str(h)), *(len(report.fmt(r[i])) for r in rows)) for i, h in enumerate(header)]
    print("  ".join(h.ljust(w) for h, w in zip(header, widths)))
    for row in rows:
        print("  ".join(report.fmt(v).ljust(w) for v, w in zip(row, widths)))
    print(
        f"\nwall time {total:.1f} s (runs {raw['wall_s']:.1f} s on {config.jobs} process(es), "
        f"figures {results['timing']['figures_s']:.1f} s)"
    )
    print(f"results: {out / 'results.json'}\nreport:  {out / 'report.md'}")
    return 0
