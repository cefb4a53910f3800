"""What every service process does the same way: options, logging, the Zenoh session, liveliness, signals,
and counting the inputs it rejects.

A service is a module with `NAME`, `add_arguments(parser)` and `serve(ctx, args)`; `serve` runs until
`ctx.stop` is set (SIGINT or SIGTERM) and returns. `run_service` wraps it so that the process exits 0 on those
signals, with its session closed and its liveliness token gone.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from types import ModuleType

import zenoh

from shared.errors import HandmapError, MessageError
from shared.transport import config as zconfig
from shared.transport.keys import DEFAULT_SESSION, Keys, check_name

log = logging.getLogger("handmap.service")
SWITCH_INTERVAL_S = 0.0002


class Rejections:
    """Counts rejected inputs by reason and logs them without flooding: the first few, then one line in 100."""

    FIRST_LOGGED = 5

    def __init__(self, logger: logging.Logger):
        self.counts: Counter[str] = Counter()
        self._log = logger
        self._lock = threading.Lock()

    def reject(self, error: MessageError, where: str) -> None:
        with self._lock:
            self.counts[error.reason] += 1
            n = self.counts[error.reason]
        if n <= self.FIRST_LOGGED or n % 100 == 0:
            self._log.warning("rejected %s (%s #%d): %s", where, error.reason, n, error)

    @property
    def total(self) -> int:
        return sum(self.counts.values())


@dataclass
class ServiceContext:
    name: str
    keys: Keys
    session: zenoh.Session
    log: logging.Logger
    stop: threading.Event = field(default_factory=threading.Event)
    rejections: Rejections | None = None
    # Called after the Zenoh session has closed (e.g. joining threads that were blocked receiving).
    on_close: list[Callable[[], object]] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.rejections = Rejections(self.log)


def add_common_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--session",
        default=os.environ.get("HANDMAP_SESSION", DEFAULT_SESSION),
        help="session name: every key is under handmap/<session>/ [env HANDMAP_SESSION, default %(default)s]",
    )
    parser.add_argument(
        "--name",
        default=os.environ.get("HANDMAP_SERVICE_NAME"),
        help="service name for the liveliness token and logs [env HANDMAP_SERVICE_NAME; e.g. mapper-<hand>]",
    )
    zconfig.add_arguments(parser)


def run_service(
    name: str, args: argparse.Namespace, serve: Callable[[ServiceContext, argparse.Namespace], None], role: str = "peer"
) -> int:
    """Open the session, announce liveliness, log the effective config once, serve until a signal; exit code."""
    name = check_name(args.name or name, "service name")
    logger = logging.getLogger(f"handmap.{name}")
    keys = Keys(args.session)
    settings = zconfig.settings_for(role, args)
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        logger.info("received %s, stopping", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    effective = {k: v for k, v in vars(args).items() if k != "func"}
    logger.info("config %s", json.dumps({"service": name, **effective, "zenoh": settings.describe()}, default=str))
    zenoh.init_log_from_env_or("error")
    # Zenoh delivers samples on its own threads; a short GIL switch interval bounds how long they wait for a busy
    # main thread (Python's default is 5 ms, a whole command period several times over).
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    started = time.monotonic()
    try:
        with zenoh.open(settings.build()) as session:
            ctx = ServiceContext(name=name, keys=keys, session=session, log=logger, stop=stop)
            token = session.liveliness().declare_token(keys.alive(name))
            try:
                serve(ctx, args)
            finally:
                token.undeclare()
        for callback in ctx.on_close:
            callback()
    except zenoh.ZError as exc:
        raise HandmapError(f"{name}: zenoh session failed: {exc}") from None
    logger.info("stopped after %.1f s", time.monotonic() - started)
    return 0


def service_main(module: ModuleType) -> int:
    """`python -m services.<name>`: the same parser and behaviour as `handmap <name>`."""
    from shared.cli.main import main

    return main([module.NAME, *sys.argv[1:]])
