"""The recorder service: `RecorderNode` (shared/nodes/recorder.py) behind a queued subscriber to every key of the
session; its options are in __init__.py."""

from __future__ import annotations

import argparse
import json
import platform
from datetime import UTC, datetime
from pathlib import Path

from shared import __version__
from shared.models.hands.registry import hand_locations
from shared.nodes.recorder import RecorderNode
from shared.runtime.observer import QueuedObserver
from shared.runtime.service import ServiceContext
from shared.wire.recording.folders import RUN_FILE, session_folder
from shared.wire.recording.stack import versions


def metadata(args: argparse.Namespace, session: str, out: Path) -> dict[str, dict[str, str]]:
    meta = {
        "session": session,
        "handmap_version": __version__,
        "python": platform.python_version(),
        "host": platform.node(),
        "started_utc": datetime.now(UTC).isoformat(),
    }
    meta.update(item.split("=", 1) for item in args.meta if "=" in item)
    records = {"session": meta, "stack": {name: v or "not installed" for name, v in versions().items()}}
    if (out / RUN_FILE).is_file():
        records["run"] = {"json": (out / RUN_FILE).read_text()}
    return records


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    out = Path(args.out) if args.out else session_folder(ctx.keys.session)
    meta = metadata(args, ctx.keys.session, out)
    hands = hand_locations([args.primary, *args.hands])
    node = RecorderNode(ctx.keys, out, args.flush_ms / 1e3, meta, ctx.rejections, ctx.log, hands=hands)
    ctx.log.info("recording %s to %s", ", ".join(ctx.keys.observed), node.writer.path)
    observer = QueuedObserver(ctx.session, ctx.keys.observed, node.on_message, ctx.rejections, on_failure=ctx.stop.set)
    ctx.counters["messages_written"] = lambda: node.writer.messages
    ctx.counters["bytes_written"] = lambda: node.writer.bytes
    ctx.counters["lead_in_skipped"] = lambda: node.lead_in_skipped
    ctx.counters["backlog_max"] = lambda: observer.backlog_max
    ctx.counters["unhandled_at_stop"] = lambda: observer.unhandled
    observer.start()
    ctx.ready()
    ctx.wait_for_stop()
    # No Zenoh call between the stop and the file's close: the subscriber goes with the session, whose close is
    # time-guarded (shared/runtime/service.py), so a network that hangs at shutdown cannot cost the file its
    # summary through the launcher's SIGKILL after its grace period.
    try:
        observer.stop()
    except BaseException:
        node.abandon()
        raise
    if observer.unhandled:
        ctx.log.warning("%d samples still queued at the stop were not written (a backlog)", observer.unhandled)
    summary = {**node.close(), "backlog_max": observer.backlog_max, "unhandled_at_stop": observer.unhandled}
    ctx.log.info("finished %s", json.dumps(summary))
