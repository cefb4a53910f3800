"""`handmap bench ...`: benchmarks that print numbers."""

from __future__ import annotations

import argparse
import json

from shared.mapping import MODES


def register(sub: argparse._SubParsersAction) -> None:
    bench = sub.add_parser("bench", help="benchmarks: mapper")
    bsub = bench.add_subparsers(dest="bench_command", metavar="BENCH", required=True)
    p = bsub.add_parser("mapper", help="map the tip-to-tip motion onto a hand: compute time and accuracy")
    p.add_argument("--hand", required=True, help="target hand name or folder")
    p.add_argument("--mode", choices=MODES, default="workspace")
    p.add_argument("--frames", type=int, default=5000, help="frames over the motion (default 5000)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=cmd_mapper)


def cmd_mapper(args: argparse.Namespace) -> int:
    from shared.bench.mapper import run

    if args.frames < 2:
        raise SystemExit("handmap bench mapper: --frames must be at least 2")
    out = run(args.hand, args.mode, args.frames)
    if args.json:
        print(json.dumps(out))
        return 0
    c = out["compute_us"]
    print(f"{out['hand']} / {out['mode']}: {out['frames']} frames")
    print(f"  compute per frame [us]: median {c['median']:.1f}  p99 {c['p99']:.1f}  max {c['max']:.1f}")
    print(f"  contact gap while PH tips touch [mm]: {out['contact_gap_mm']}")
    print(f"  joint phase error max [rad]: {out['joint_phase_error_max_rad']:.3g}")
    print(f"  largest joint step between frames [rad]: {out['max_joint_step_rad']:.4f}")
    return 0
