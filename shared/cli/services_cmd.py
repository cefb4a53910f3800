"""`handmap router|source|mapper|sim|...`: each service of the graph as a subcommand, as `python -m services.X`."""

from __future__ import annotations

import argparse
import importlib

SERVICES = ("router", "source", "mapper", "sim", "recorder", "metrics")


def register(sub: argparse._SubParsersAction) -> None:
    for name in SERVICES:
        module = importlib.import_module(f"services.{name}")
        parser = sub.add_parser(name, help=module.HELP, description=module.__doc__)
        module.add_arguments(parser)
        parser.set_defaults(func=module.run)
