"""`handmap router|source|mapper|sim|recorder|metrics`: each service of the graph, as `python -m services.<name>`.

The CLI does not import the services (they build on this library, not the other way round): their subcommands
hand the process over to `python -m services.<name>` with the same arguments, so `handmap sim --help` is the
service's own help.
"""

from __future__ import annotations

import argparse
import os
import sys

from shared.apps.launch.services import SERVICES


def register(sub: argparse._SubParsersAction) -> None:
    for name, help_text in SERVICES.items():
        sub.add_parser(name, help=help_text, add_help=False)


def exec_service(name: str, argv: list[str]) -> None:
    """Become `python -m services.<name> ARGV` (same process id, signals and exit code)."""
    sys.stdout.flush()
    sys.stderr.flush()
    os.execv(sys.executable, [sys.executable, "-m", f"services.{name}", *argv])
