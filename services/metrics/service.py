"""The metrics logger's process body; its options are in services/metrics/__init__.py.

The subscriber callback only queues the bytes, so however slow the figures or Rerun get, no publisher waits and
the command path never slows; a worker thread decodes and processes in arrival order.
"""

from __future__ import annotations

import argparse
import json
import queue
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

from services.recorder.service import default_out
from shared.errors import HandmapError, MessageError
from shared.messages import HandJoints, HandState, MappingInfo, decode
from shared.metrics.session import SessionMetrics
from shared.runtime.service import ServiceContext

STOP = object()
RATE_LOG_PERIOD_S = 5.0  # each stream's rate is its own series (a Rerun chunk each per flush): sampled sparsely
# Rerun's file sink keeps a few KB per chunk (a chunk per series and flush) until the .rrd closes. The views are
# flushed every second, and not earlier by row count: at 1 kHz the SDK's default of a flush per 2000 rows made
# ~3 flushes a second and grew the logger by ~4.5 MB a minute (measured in-process, 12 series); a flush a second
# costs ~0.5 MB a minute, with views up to 1 s behind.
VIEW_FLUSH_S = 1.0
VIEW_FLUSH_ROWS = 100_000  # a backstop only: 1 s of 1 kHz rows of 12 series is 12 000


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    out = Path(args.out) if args.out else default_out(ctx.keys.session)
    out.mkdir(parents=True, exist_ok=True)
    requested = {"ph/joints": args.requested_rate} if args.requested_rate else {}
    metrics = SessionMetrics(ctx.keys, requested, primary=args.primary)
    rrd = out / "session.rrd"
    viewers: list = []  # the worker's HandViewer, once open
    failed: list[HandmapError] = []  # why the worker could not open it
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    processed = {"n": 0, "backlog_max": 0}
    ctx.counters["messages_processed"] = lambda: processed["n"]
    ctx.counters["backlog_max"] = lambda: processed["backlog_max"]

    def on_sample(sample: zenoh.Sample) -> None:
        inbox.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    def log_rates(viewer) -> bool:
        """Each stream's rate over its last 2 s; whether any stream had one."""
        stamp, logged = time.time_ns(), False
        for name, st in metrics.streams.items():
            window = np.asarray(st.recent)
            window = window[window > stamp - 2_000_000_000]
            if window.size > 1:
                viewer.log_rate(name, stamp, (window.size - 1) / ((window[-1] - window[0]) / 1e9))
                logged = True
        return logged

    def work() -> None:
        # Opening the viewer (Rerun, the hand models) takes a few hundred ms: the service is ready before, its
        # subscriber queuing what arrives meanwhile, so a restarted metrics logger is back at once.
        nonlocal rrd
        viewer = None
        if not args.no_viewer:
            try:
                viewer, rrd = open_viewer(args, rrd, [args.primary, *args.hands])
            except Exception as exc:  # e.g. a Rerun sink that cannot open: the service stops with this error
                failed.append(HandmapError(f"cannot open the Rerun views: {exc}"))
                ctx.stop.set()
                return
            viewers.append(viewer)

            def on_receipt(hand: str, t_ns: int, values: dict[str, float]) -> None:
                viewer.log_latencies(t_ns, {stage: ns / 1e3 for stage, ns in values.items()})

            metrics.on_receipt = on_receipt
        last_rates = time.monotonic() - RATE_LOG_PERIOD_S + 1.0  # the first rates after a second
        while True:
            item = inbox.get()
            if item is STOP:
                if viewer is not None:
                    log_rates(viewer)  # every stream's last rate, however short the session
                return
            key, payload, log_ns = item
            kind = ctx.keys.message_type(key)
            if kind is None or not hasattr(kind(), "header"):
                continue
            try:
                message = decode(payload, kind)
            except MessageError as exc:
                ctx.rejections.reject(exc, f"message on {key}")
                continue
            try:
                metrics.add(key, message, log_ns)
                if viewer is not None:
                    show(viewer, message)
            except Exception as exc:  # a figure or a view failing must not end the logger: count it, go on
                ctx.rejections.reject(
                    MessageError("unprocessable", f"{type(exc).__name__}: {exc}"), f"message on {key}"
                )
                continue
            processed["n"] += 1
            processed["backlog_max"] = max(processed["backlog_max"], inbox.qsize())
            if viewer is not None:
                now = time.monotonic()
                if now - last_rates >= RATE_LOG_PERIOD_S and log_rates(viewer):
                    last_rates = now  # (until a stream has two samples, it tries again at the next message)

    thread = threading.Thread(target=work, name="metrics")
    thread.start()
    sub = ctx.session.declare_subscriber(ctx.keys.everything, on_sample)
    ctx.ready()
    ctx.wait_for_stop()
    sub.undeclare()
    inbox.put(STOP)
    thread.join()
    if failed:
        raise failed[0]
    files = {"mcap": str(out / "session.mcap"), "rrd": str(rrd) if viewers and rrd else None}
    for viewer in viewers:
        viewer.close()
    summary = metrics.summary(files)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    e2e = summary["latency_us"].get("end_to_end", {})
    ctx.log.info("wrote %s (end to end p50 %s us)", out / "summary.json", round(e2e.get("p50", float("nan"))))


def open_viewer(args: argparse.Namespace, default_rrd: Path, hands: list[str]):
    """The HandViewer of `hands` on the sink the Rerun flags ask for; returns it and the .rrd path (None when the
    views go only to a viewer). Zenoh owns `--connect`, so Rerun's is `--rerun-connect` here."""
    import rerun as rr

    from shared.hands import load_hand
    from shared.viewer import HandViewer, start_recording

    sink = argparse.Namespace(
        headless=True,
        connect=args.rerun_connect,
        serve=args.serve,
        url=args.url,
        save=args.save,
        stdout=args.stdout,
    )
    streaming = sink.connect or sink.serve or sink.stdout or sink.url
    rrd = Path(args.save) if args.save else (None if streaming else default_rrd)
    rec = start_recording(sink, "handmap", default_rrd)
    if args.spawn:  # a local viewer as well as the file
        rec.spawn(connect=False)
        sinks = [rr.GrpcSink()] + ([rr.FileSink(str(rrd))] if rrd else [])
        rec.set_sinks(*sinks)
    unique = list(dict.fromkeys(hands))
    return HandViewer([load_hand(h) for h in unique], rec, flush_period_s=VIEW_FLUSH_S, flush_rows=VIEW_FLUSH_ROWS), rrd


def show(viewer, message) -> None:
    """Hands, targets and gains to Rerun (the viewer decimates the visuals to its own rate). Hands the viewer was
    not opened with are skipped."""
    if getattr(message, "hand", None) not in viewer.hand_names:
        return
    if isinstance(message, HandJoints | HandState):
        viewer.log_target(message.hand, message.header.stamp_ns, np.array(message.positions))
    elif isinstance(message, MappingInfo):
        t = message.lineage.source_stamp_ns
        viewer.log_gains(message.hand, t, [f.k for f in message.fingers])
        viewer.log_targets(message.hand, t, np.array([[f.target.x, f.target.y, f.target.z] for f in message.fingers]))
