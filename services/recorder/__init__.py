"""The recorder: every stream of a session into one MCAP file, the bytes as sent, with their schemas.

Receiving and writing are decoupled by a queue, so a slow disk never slows a publisher (the streams it records
are reliable: a blocked subscriber would push back on them). On SIGINT/SIGTERM the queue is drained and the file
finished (summary, indexes, footer).
"""

from __future__ import annotations

import argparse
import os

from shared.runtime.service import add_common_arguments

NAME = "recorder"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    env = os.environ.get
    parser.add_argument(
        "--out",
        default=env("HANDMAP_OUT_DIR"),
        help="session folder; the file is <out>/session.mcap [env HANDMAP_OUT_DIR; recordings/<UTC time>_<session>]",
    )
    parser.add_argument("--flush-ms", type=float, default=50.0, help="close and flush a chunk this often [ms]")
    parser.add_argument("--primary", default=env("HANDMAP_PRIMARY", "paradigmatic"), help="primary hand")
    parser.add_argument(
        "--hand",
        dest="hands",
        action="append",
        default=[h for h in (env("HANDMAP_HANDS") or "").split(",") if h],
        help="target hand whose folder the recording carries (repeatable; hands by name are found by name too) "
        "[env HANDMAP_HANDS, comma-separated]",
    )
    parser.add_argument(
        "--meta", action="append", default=[], metavar="KEY=VALUE", help="extra session metadata (repeatable)"
    )


def run(args: argparse.Namespace) -> int:
    from services.recorder.service import serve
    from shared.runtime.service import OBSERVER_NICENESS, run_service

    return run_service(NAME, args, serve, niceness=OBSERVER_NICENESS, trim_heap=True)
