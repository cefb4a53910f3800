"""Entry point of the `handmap` command: parses arguments, dispatches, and turns bad input into a message.

Every command group lives in its own module with a `register(subparsers)` function that adds its parser and sets
`func` to a callable taking the parsed arguments and returning the exit code.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys

# Single-threaded BLAS before numpy loads: the matrices here are tiny, and BLAS worker threads that spin-wait
# steal the cores the other services of the graph need (measured: mapper compute ×3 under the graph's load).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from shared import __version__  # noqa: E402
from shared.errors import HandmapError  # noqa: E402


def build_parser() -> argparse.ArgumentParser:
    from shared.cli import bench_cmd, eval_cmd, hands_cmd, run_cmd, services_cmd, sessions_cmd, up_cmd

    parser = argparse.ArgumentParser(
        prog="handmap",
        description="Map human hand motion onto robot hands: hand models, mapping, the service graph, sessions.",
    )
    parser.add_argument("--version", action="version", version=f"handmap {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for module in (run_cmd, hands_cmd, up_cmd, sessions_cmd, bench_cmd, services_cmd, eval_cmd):
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args) or 0)
    except HandmapError as exc:
        print(f"handmap: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
