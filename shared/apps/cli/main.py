"""Entry point of the `handmap` command: parses arguments, dispatches, and turns bad input into a message.

Every command group lives in its own module with a `register(subparsers)` function that adds its parser and sets
`func` to a callable taking the parsed arguments and returning the exit code.
"""

from __future__ import annotations

import argparse
import sys

from shared import __version__
from shared.runtime.entry import guarded  # first: it sets up BLAS before numpy loads


def build_parser() -> argparse.ArgumentParser:
    from shared.apps.cli import bench_cmd, eval_cmd, hands_cmd, run_cmd, services_cmd, sessions_cmd, up_cmd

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
    from shared.apps.cli.services_cmd import SERVICES, exec_service

    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] in SERVICES:
        exec_service(argv[0], argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    return guarded(lambda: args.func(args), args.verbose)


if __name__ == "__main__":
    sys.exit(main())
