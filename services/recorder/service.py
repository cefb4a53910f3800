"""The recorder service's process body; its options are in services/recorder/__init__.py."""

from __future__ import annotations

import argparse
import json
import os
import platform
import queue
import threading
import time
from datetime import UTC, datetime
from pathlib import Path

import zenoh

from shared import __version__
from shared.errors import MessageError
from shared.messages import decode
from shared.recording.writer import RecordingError, SessionWriter
from shared.runtime.service import ServiceContext

STOP = object()


def default_out(session: str) -> Path:
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    return Path("recordings") / f"{stamp}_{session}"


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    out = Path(args.out) if args.out else default_out(ctx.keys.session)
    target = out / "session.mcap"
    if target.exists():
        # A recorder restarted into its session (after a crash) must not overwrite what its predecessor wrote.
        n = 1
        while (out / f"session.{n}.mcap").exists():
            n += 1
        target.rename(out / f"session.{n}.mcap")
        ctx.log.warning("kept the previous %s as session.%d.mcap (handmap recover repairs it if incomplete)", target, n)
    writer = SessionWriter(target, flush_interval_s=args.flush_ms / 1e3)
    meta = {
        "session": ctx.keys.session,
        "handmap_version": __version__,
        "python": platform.python_version(),
        "host": platform.node(),
        "started_utc": datetime.now(UTC).isoformat(),
    }
    meta.update(item.split("=", 1) for item in args.meta if "=" in item)
    writer.metadata("session", meta)
    run_meta = os.environ.get("HANDMAP_RUN_META")
    if run_meta:
        writer.metadata("run", {"json": run_meta})
    ctx.log.info("recording %s to %s", ctx.keys.everything, writer.path)
    inbox: queue.SimpleQueue = queue.SimpleQueue()
    backlog = {"max": 0}

    def on_sample(sample: zenoh.Sample) -> None:
        inbox.put((str(sample.key_expr), sample.payload.to_bytes(), time.time_ns()))

    failed: list[RecordingError] = []

    def write_loop() -> None:
        while True:
            item = inbox.get()
            if item is STOP:
                return
            key, payload, log_ns = item
            kind = ctx.keys.message_type(key)
            if kind is None:
                continue
            try:
                if hasattr(kind(), "header"):
                    message = decode(payload, kind)
                    publish_ns, seq = message.header.stamp_ns, message.header.seq
                else:  # foxglove messages carry no handmap header
                    kind.FromString(payload)
                    publish_ns, seq = log_ns, 0
            except Exception as exc:  # MessageError, or a foxglove payload that does not parse
                error = exc if isinstance(exc, MessageError) else MessageError("undecodable", str(exc))
                ctx.rejections.reject(error, f"message on {key}")
                continue
            try:
                writer.write(key, kind, payload, log_ns, publish_ns, seq)
            except RecordingError as exc:
                failed.append(exc)
                ctx.stop.set()
                return
            size = inbox.qsize()
            if size > backlog["max"]:
                backlog["max"] = size

    ctx.counters["messages_written"] = lambda: writer.messages
    ctx.counters["bytes_written"] = lambda: writer.bytes
    ctx.counters["backlog_max"] = lambda: backlog["max"]
    thread = threading.Thread(target=write_loop, name="writer")
    thread.start()
    ctx.session.declare_subscriber(ctx.keys.everything, on_sample)  # a callback subscriber: lives with the session
    ctx.ready()
    ctx.wait_for_stop()
    # No Zenoh call between the stop and the file's close: the subscriber goes with the session, whose close is
    # time-guarded (shared/runtime/service.py), so a network that hangs at shutdown cannot cost the file its
    # summary (a restarted recorder was once SIGKILLed at a graph's stop, 10 s after its SIGTERM). Samples that
    # arrive after STOP stay in the queue unwritten until the session goes.
    inbox.put(STOP)
    thread.join()
    if failed:
        writer.closed = True  # the file cannot be finished; what was flushed can be recovered
        raise failed[0]
    writer.close()
    summary = {
        "file": str(writer.path),
        "messages": writer.messages,
        "bytes": writer.bytes,
        "backlog_max": backlog["max"],
    }
    ctx.log.info("finished %s", json.dumps(summary))
