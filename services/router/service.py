"""The router service's process body; its options are in services/router/__init__.py."""

from __future__ import annotations

import argparse

from shared.runtime.service import ServiceContext


def serve(ctx: ServiceContext, _args: argparse.Namespace) -> None:
    ctx.log.info("routing as zenoh id %s", ctx.session.info.zid())
    ctx.ready()
    ctx.wait_for_stop()
