"""The Zenoh router, run in Python: peers connect to it to find each other, clients route through it."""

from __future__ import annotations

import argparse

from shared.runtime.service import add_common_arguments

NAME = "router"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser)


def run(args: argparse.Namespace) -> int:
    from services.router.service import serve
    from shared.runtime.service import run_service

    return run_service(NAME, args, serve, role="router")
