"""What every service process does the same way: options, logging, the Zenoh session, liveliness, signals,
and counting the inputs it rejects.

A service is a module with `NAME`, `add_arguments(parser)` and `serve(ctx, args)`; `serve` declares what it
subscribes to, calls `ctx.ready()` (which declares its liveliness token), runs until `ctx.stop` is set (SIGINT or
SIGTERM) and returns. `run_service` wraps it so that the process exits 0 on those
signals, with its session closed and its liveliness token gone.

Started as the launcher's warm standby (shared/runtime/standby.py), a service that supports it loads everything,
then calls `ctx.take_over()` before it publishes anything: that blocks until the launcher hands it the service.
Its statuses begin there, so that an idle standby is never counted as an incarnation of the service.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from shared.algorithms.mapping.parameters import MODES
from shared.core.errors import HandmapError, MessageError
from shared.nodes.base import Rejections
from shared.runtime import cpu_latency, heap
from shared.runtime.signals import stop_on_signals
from shared.runtime.standby import Standby, is_standby, standby_name
from shared.wire.messages import M, ServiceStatus, decode
from shared.wire.transport import config as zconfig
from shared.wire.transport.channels import Outlet, flush_observer_copies
from shared.wire.transport.keys import DEFAULT_SESSION, Keys, check_name

log = logging.getLogger("handmap.service")
SWITCH_INTERVAL_S = 0.0002


@dataclass
class ServiceContext:
    name: str
    keys: Keys
    session: zenoh.Session
    log: logging.Logger
    stop: threading.Event = field(default_factory=threading.Event)
    rejections: Rejections = field(init=False)  # the service's, made from its log (`__post_init__`)
    # Called after the Zenoh session has closed (e.g. joining threads that were blocked receiving).
    on_close: list[Callable[[], object]] = field(default_factory=list)
    # The service's own counters, published in its status messages: name -> callable giving the current value.
    counters: dict[str, Callable[[], int]] = field(default_factory=dict)

    token: zenoh.LivelinessToken | None = None
    standby: Standby | None = None  # started as a warm standby: set until `take_over` returns
    status: StatusPublisher | None = None  # from the start, or in a standby from the take-over

    def __post_init__(self) -> None:
        self.rejections = Rejections(self.log)

    def take_over(self) -> bool:
        """In a warm standby: announce it (`<name>.standby`), block until the launcher hands it the service, then
        begin the statuses; True to go on serving, False if it is to stop instead. In a live process: True."""
        standby = self.standby
        if standby is None:
            return True
        token = self.session.liveliness().declare_token(self.keys.alive(standby_name(self.name)))
        self.log.info("standby: loaded and idle, ready to take over")
        taken = standby.wait()
        token.undeclare()
        self.standby = None
        if taken:
            self.log.info("took over")
            self.status = StatusPublisher(self, time.monotonic())
        return taken

    def ready(self) -> None:
        """Announce the service (its liveliness token) once its subscriptions are declared: whoever waits for the
        token may then publish to it without losing the first messages. (A standby takes over first.)"""
        if self.token is None and self.take_over():
            self.token = self.session.liveliness().declare_token(self.keys.alive(self.name))
            self.log.info("ready")

    def wait_for_stop(self) -> None:
        """Block until a signal (or the service itself) asks to stop."""
        self.stop.wait()

    def subscribe(self, key: str, kind: type[M], handler: Callable[[M, int], object], what: str) -> None:
        """Deliver each sample on `key` decoded as `kind`, with its receive time (`time.time_ns()`), to
        `handler`; what does not decode is rejected as `what` (counted, logged) and goes no further. The
        subscriber lives as long as the session."""

        def on_sample(sample: zenoh.Sample) -> None:
            received_ns = time.time_ns()
            try:
                message = decode(sample.payload.to_bytes(), kind)
            except MessageError as exc:
                self.rejections.reject(exc, what)
                return
            handler(message, received_ns)

        self.session.declare_subscriber(key, on_sample)


class StatusPublisher:
    """Publishes the service's ServiceStatus once a second and a final one when it stops."""

    PERIOD_S = 1.0

    def __init__(self, ctx: ServiceContext, started: float):
        """`started` [s, time.monotonic()]: when the incarnation began serving (a standby: its take-over)."""
        self.ctx, self.started, self.kind = ctx, started, ServiceStatus
        # This incarnation's start on the wall clock [ns], in every status: it tells a restarted service's statuses
        # from its predecessor's, so that the session's figures add up both (shared/wire/messages/status.py).
        self.started_ns = time.time_ns() - int((time.monotonic() - started) * 1e9)
        self.outlet = Outlet(ctx.session, ctx.keys.status(ctx.name), ctx.name, latest_value=False)
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, name="status", daemon=True)
        self._thread.start()

    def publish(self, final: bool = False) -> None:
        ctx = self.ctx
        msg = self.kind(
            service=ctx.name, uptime_s=time.monotonic() - self.started, final=final, started_ns=self.started_ns
        )
        msg.rejected.update(dict(ctx.rejections.counts))
        for name, read in list(ctx.counters.items()):
            msg.counters[name] = int(read())
        self.outlet.put(msg)

    def _run(self) -> None:
        while not self._done.wait(self.PERIOD_S):
            try:
                self.publish()
            except zenoh.ZError:
                return

    def stop(self) -> None:
        self._done.set()
        self._thread.join()
        with contextlib.suppress(zenoh.ZError):
            self.publish(final=True)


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


def add_cpu_latency_argument(parser: argparse.ArgumentParser) -> None:
    """`--cpu-latency-us` of the command-path services (source, mapper, simulator, ros2): see runtime/cpu_latency.py."""
    parser.add_argument(
        "--cpu-latency-us",
        type=int,
        default=int(os.environ.get("HANDMAP_CPU_LATENCY_US") or cpu_latency.DEFAULT_US),
        metavar="US",
        help="hold the CPUs' wakeup latency at most this many µs while running; negative: no request "
        f"[env HANDMAP_CPU_LATENCY_US; {cpu_latency.DEFAULT_US}]",
    )


def add_mode_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """`--mode`: the graph's mapping mode, for the mapper (which maps with it) and for the simulator and the
    metrics logger (which place and show the cylinder's rod where it brings the tips); unset: the hand's own."""

    parser.add_argument(
        "--mode",
        default=os.environ.get("HANDMAP_MODE") or None,
        choices=MODES,
        help=f"{what}: {', '.join(MODES)} [env HANDMAP_MODE; the hand's [mapping] mode]",
    )


def add_stale_argument(parser: argparse.ArgumentParser, what: str) -> None:
    """`--stale-after`: shared by the mapper and the simulator, which both hold their output when input stops."""
    parser.add_argument(
        "--stale-after",
        type=float,
        default=float(os.environ.get("HANDMAP_STALE_AFTER_MS") or 50.0),
        metavar="MS",
        help=f"no {what} for this long [ms] marks the input stale: the output holds [env HANDMAP_STALE_AFTER_MS; 50]",
    )


CLOSE_TIMEOUT_S = 3.0  # [s] the Zenoh session's close may take this long at most


def _exit_hung(logger: logging.Logger) -> None:
    logger.warning("the zenoh session did not close within %.0f s; exiting", CLOSE_TIMEOUT_S)
    logging.shutdown()
    os._exit(0)


OBSERVER_NICENESS = 10  # [-] nice increment of the processes that only watch the command path


def run_service(
    name: str,
    args: argparse.Namespace,
    serve: Callable[[ServiceContext, argparse.Namespace], None],
    role: str = "peer",
    niceness: int = 0,
    trim_heap: bool = False,
) -> int:
    """Open the session, announce liveliness, log the effective config once, serve until a signal; exit code.

    `niceness` > 0 lowers the process's CPU priority: the observers (recorder, metrics logger) take what the
    command path leaves, so on a busy machine they fall behind (their queues absorb it) rather than delay it.
    `trim_heap` returns freed heap to the OS every few seconds (shared/runtime/heap.py), for those same observers.
    """
    if niceness:
        # Niced, not the SCHED_IDLE class: on a saturated machine an idle-class observer gets no CPU at all, its
        # Zenoh threads stop draining the sockets, and the reliable streams' blocking publishers wait for it.
        os.nice(niceness)
    name = check_name(args.name or name, "service name")
    logger = logging.getLogger(f"handmap.{name}")
    keys = Keys(args.session)
    settings = zconfig.settings_for(role, args)
    stop = threading.Event()
    if trim_heap:
        heap.start_trimming(stop)

    stop_on_signals(stop, lambda sig: logger.info("received %s, stopping", sig.name))
    effective = {k: v for k, v in vars(args).items() if k != "func"}
    if hasattr(args, "cpu_latency_us"):  # the command-path services
        effective["cpu_latency"] = cpu_latency.hold_cpu_latency(args.cpu_latency_us)
    logger.info("config %s", json.dumps({"service": name, **effective, "zenoh": settings.describe()}, default=str))
    zenoh.init_log_from_env_or("error")
    # Zenoh delivers samples on its own threads; a short GIL switch interval bounds how long they wait for a busy
    # main thread (Python's default is 5 ms, a whole command period several times over).
    # An observer gets no samples on Zenoh's threads (shared/runtime/observer.py): it keeps Python's default.
    if not niceness:
        sys.setswitchinterval(SWITCH_INTERVAL_S)
    started = time.monotonic()
    try:
        with zenoh.open(settings.build()) as session:
            ctx = ServiceContext(name=name, keys=keys, session=session, log=logger, stop=stop)
            if is_standby():
                ctx.standby = Standby(stop)
            else:
                ctx.status = StatusPublisher(ctx, started)
            try:
                serve(ctx, args)
            finally:
                # Everything of value is done (files closed); the goodbye (final status, token) and Zenoh's close
                # are best effort: if they hang (seen when the routers go at the same moment), end the process
                # rather than outlive the launcher's SIGTERM grace period.
                guard = threading.Timer(CLOSE_TIMEOUT_S, _exit_hung, args=(logger,))
                guard.daemon = True
                guard.start()
                with contextlib.suppress(zenoh.ZError):
                    flush_observer_copies()  # the last messages' batches, before the observers stop
                if ctx.status is not None:  # (a standby that never took over has sent none)
                    ctx.status.stop()
                if ctx.token is not None:
                    ctx.token.undeclare()
        guard.cancel()
        for callback in ctx.on_close:
            callback()
    except zenoh.ZError as exc:
        raise HandmapError(f"{name}: zenoh session failed: {exc}") from None
    logger.info("stopped after %.1f s", time.monotonic() - started)
    stuck = [t.name for t in threading.enumerate() if t is not threading.current_thread() and not t.daemon]
    if stuck:
        # A receive loop that the closed session did not wake (seen with client sessions): the interpreter would
        # wait for it forever at exit. Everything is finished, so leave now.
        logger.warning("threads %s still blocked after the session closed; exiting", stuck)
        logging.shutdown()
        os._exit(0)
    return 0
