"""The metrics logger service: `MetricsNode` (shared/nodes/metrics.py) behind a queued subscriber to every key of
the session, its views on Rerun; its options are in __init__.py."""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from shared.core.errors import HandmapError
from shared.core.hand_rates import hand_rates_from
from shared.core.sides import hand_sides_from, sides_of
from shared.models.hands import load_hand
from shared.models.hands.registry import primary_for_side
from shared.nodes.metrics import SCORE_RATE_HZ, VIEW_RATE_HZ, MetricsNode
from shared.runtime.observer import QueuedObserver
from shared.runtime.service import ServiceContext
from shared.wire.recording.folders import session_folder

# Rerun's file sink keeps a few KB per chunk (a chunk per entity and flush) until the .rrd closes, for the file's
# index; a rarer flush makes fewer chunks, so a file alone is flushed every 30 s and a live viewer, which a person
# watches, every second. The views are that much later in the file only: the MCAP has every message.
# (docs/performance.md: the logger's memory per flush period.)
LIVE_VIEW_FLUSH_S = 1.0
FILE_VIEW_FLUSH_S = 30.0
VIEW_FLUSH_ROWS = 500_000  # a backstop only: 30 s of 60 Hz rows of 12 series is 21 600


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    out = Path(args.out) if args.out else session_folder(ctx.keys.session)
    out.mkdir(parents=True, exist_ok=True)
    requested = {"ph/joints": args.requested_rate} if args.requested_rate else {}
    for hand, rate in hand_rates_from(os.environ).items():  # a hand mapped below the source's rate
        for stream in ("command", "mapping"):
            requested[f"th/{hand}/{stream}"] = min(rate, args.requested_rate or rate)
    node = MetricsNode(
        ctx.keys,
        requested,
        args.primary,
        ctx.rejections,
        ctx.log,
        hands=args.hands,
        mode=args.mode,
        score_rate_hz=SCORE_RATE_HZ,
        view_rate_hz=VIEW_RATE_HZ,
    )
    rrd: Path | None = None

    def open_viewer() -> None:
        # Opening the viewer (Rerun, the hand models) takes a few hundred ms: the service is ready before, its
        # subscriber queuing what arrives meanwhile, so a restarted metrics logger is back at once.
        nonlocal rrd
        if args.no_viewer:
            return
        # Each side's PH (the graph's sides, HANDMAP_SIDES: the right alone unless a hand follows the left).
        sides = sides_of(os.environ.get("HANDMAP_SIDES") or "right")
        primaries = [primary_for_side(load_hand(args.primary), side).name for side in sorted(sides, reverse=True)]
        from shared.apps.viewer.sinks import open_session_viewer

        sink = argparse.Namespace(
            connect=args.rerun_connect, serve=args.serve, url=args.url, save=args.save, stdout=args.stdout
        )
        live = bool(args.spawn or args.rerun_connect or args.serve or args.url or args.stdout)
        try:
            viewer, rrd = open_session_viewer(
                sink,
                out / "session.rrd",
                [*primaries, *args.hands],
                spawn=args.spawn,
                flush_period_s=LIVE_VIEW_FLUSH_S if live else FILE_VIEW_FLUSH_S,
                flush_rows=VIEW_FLUSH_ROWS,
                hand_sides=hand_sides_from(os.environ),
            )
        except Exception as exc:  # e.g. a Rerun sink that cannot open: the service stops with this error
            raise HandmapError(f"cannot open the Rerun views: {exc}") from None
        node.attach_viewer(viewer)

    observer = QueuedObserver(
        ctx.session,
        ctx.keys.observed_without_transforms,
        node.on_message,
        ctx.rejections,
        on_failure=ctx.stop.set,
        handle_batch=node.on_batch,
    )
    ctx.counters["messages_processed"] = lambda: observer.handled
    ctx.counters["backlog_max"] = lambda: observer.backlog_max
    ctx.counters["unhandled_at_stop"] = lambda: observer.unhandled
    observer.start(before=open_viewer)
    ctx.ready()
    ctx.wait_for_stop()
    observer.stop()
    files = {"mcap": str(out / "session.mcap"), "rrd": None}
    if node.viewer is not None:
        node.log_rates(time.time_ns())  # every stream's last rate, however short the session
        files["rrd"] = str(rrd) if rrd else None
        node.viewer.close()
    summary = node.summary(files)
    summary["unhandled_at_stop"] = observer.unhandled  # messages queued at the stop the figures could not take
    if observer.unhandled:
        ctx.log.warning("%d samples still queued at the stop are not in the figures (a backlog)", observer.unhandled)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    p50 = summary["latency_us"].get("end_to_end", {}).get("p50")
    ctx.log.info("wrote %s (end to end p50 %s)", out / "summary.json", "none" if p50 is None else f"{p50:.0f} µs")
