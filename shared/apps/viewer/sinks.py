"""Where a session's views go: an .rrd file by default, or a viewer, as Rerun's standard flags say."""

from __future__ import annotations

import argparse
from pathlib import Path

import rerun as rr

from shared.apps.viewer.recording import start_recording
from shared.apps.viewer.viewer import HandViewer
from shared.models.hands import load_hand


def open_session_viewer(
    sink: argparse.Namespace,
    default_rrd: Path,
    hands: list[str],
    *,
    spawn: bool = False,
    flush_period_s: float,
    flush_rows: int,
    hand_sides: dict[str, str] | None = None,
) -> tuple[HandViewer, Path | None]:
    """The HandViewer of `hands` on the sink `sink` asks for (`connect`, `serve`, `url`, `save`, `stdout`, as
    `rr.script_add_args` names them); returns it and the .rrd path (None when the views go only to a viewer).
    `spawn`: a local viewer as well as the file; `hand_sides`: the PH side each target hand follows."""
    sink = argparse.Namespace(headless=True, **vars(sink))
    streaming = sink.connect or sink.serve or sink.stdout or sink.url
    rrd = Path(sink.save) if sink.save else (None if streaming else default_rrd)
    rec = start_recording(sink, "handmap", default_rrd)
    if spawn:
        rec.spawn(connect=False)
        rec.set_sinks(*([rr.GrpcSink()] + ([rr.FileSink(str(rrd))] if rrd else [])))
    unique = list(dict.fromkeys(hands))
    viewer = HandViewer(
        [load_hand(h) for h in unique],
        rec,
        flush_period_s=flush_period_s,
        flush_rows=flush_rows,
        hand_sides=hand_sides,
    )
    return viewer, rrd
