"""The metrics logger: every stream of a session in, figures and Rerun views out.

Computes per-stage latency (from the stamps the messages carry), achieved rate and period jitter per stream,
drops from sequence gaps, rejected inputs (from the services' status) and the mapping's quality per finger
(`shared/nodes/figures/session.py`). It is the only process that talks to Rerun: the PH and TH hands animated by the
streamed joints, fingertip targets, gains k, latencies and rates, on the messages' own timestamps. At the end it
writes summary.json beside the recording.
"""

from __future__ import annotations

import argparse
import os

from shared.runtime.service import add_common_arguments, add_mode_argument

NAME = "metrics"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)
    env = os.environ.get
    parser.add_argument(
        "--out",
        default=env("HANDMAP_OUT_DIR"),
        help="session folder for summary.json and session.rrd [env HANDMAP_OUT_DIR; recordings/<UTC time>_<session>]",
    )
    parser.add_argument(
        "--requested-rate",
        type=float,
        default=float(env("HANDMAP_REQUESTED_RATE") or env("HANDMAP_RATE") or 0) or None,
        help="the source's requested rate [Hz], to judge the achieved one; 0: none (an input whose tracker sets "
        "the rate: camera, zenoh) [env HANDMAP_REQUESTED_RATE, else HANDMAP_RATE]",
    )
    parser.add_argument("--primary", default=env("HANDMAP_PRIMARY", "paradigmatic"), help="primary hand")
    add_mode_argument(parser, "the graph's mapping: where the cylinder's rod is shown")
    parser.add_argument(
        "--hand",
        dest="hands",
        action="append",
        default=[h for h in (env("HANDMAP_HANDS") or "").split(",") if h],
        help="target hand to show (repeatable) [env HANDMAP_HANDS, comma-separated]",
    )
    add_rerun_arguments(parser)


def add_rerun_arguments(parser: argparse.ArgumentParser) -> None:
    """Rerun's standard sink flags (rerun.script_add_args), declared here so that `handmap --help` need not import
    rerun. Zenoh already owns `--connect`, so connecting to a viewer is `--rerun-connect` (or `--url URL`)."""
    group = parser.add_argument_group("rerun", "where the views go (default: save session.rrd in the session folder)")
    group.add_argument("--headless", action="store_true", help="don't spawn a viewer")
    group.add_argument("--spawn", action="store_true", help="spawn a Rerun viewer (needs a display)")
    group.add_argument("--rerun-connect", action="store_true", help="connect to a running Rerun viewer")
    group.add_argument("--serve", action="store_true", help="host a gRPC and web server and serve the web viewer")
    group.add_argument("--url", help="connect to the Rerun viewer at this URL")
    group.add_argument("--save", help="save the views to this .rrd file (default: <out>/session.rrd)")
    group.add_argument("--stdout", action="store_true", help="write the views to standard output")
    group.add_argument("--no-viewer", action="store_true", help="compute the figures only, log nothing to Rerun")


def run(args: argparse.Namespace) -> int:
    from shared.runtime import heap

    heap.release_native_frees()  # before the service's imports load rerun and pyarrow
    from services.metrics.service import serve
    from shared.runtime.service import OBSERVER_NICENESS, run_service

    return run_service(NAME, args, serve, niceness=OBSERVER_NICENESS, trim_heap=True)
