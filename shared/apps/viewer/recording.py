"""Where a recording goes: Rerun's standard sink flags and the recording they open."""

from __future__ import annotations

import argparse
import logging
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

log = logging.getLogger(__name__)


def add_sink_arguments(parser: argparse.ArgumentParser) -> None:
    """Rerun's standard sink flags: --headless --connect --serve --url --save --stdout.

    With none of --connect/--serve/--url/--save/--stdout, `start_recording` saves to its default .rrd path (a
    service never spawns a viewer: there may be no display); --url alone implies --connect.
    """
    rr.script_add_args(parser)


def start_recording(
    args: argparse.Namespace,
    application_id: str,
    default_save: str | Path,
    *,
    recording_id: str | None = None,
    blueprint: rrb.BlueprintLike | None = None,
) -> rr.RecordingStream:
    """Open the recording and its sink from the flags of `add_sink_arguments` (`rr.script_setup`).

    `recording_id`: share one between processes to log into the same recording. `blueprint`: sent now; without
    one, none is (a `HandViewer` sends the blueprint planned for its hands). Returns the recording (also made
    Rerun's global recording by `script_setup`).
    """
    sink = argparse.Namespace(**vars(args))
    if sink.url and not (sink.connect or sink.serve or sink.stdout or sink.save):
        sink.connect = True
    if not (sink.connect or sink.serve or sink.stdout or sink.save):
        sink.save = str(default_save)
    if sink.save:
        Path(sink.save).parent.mkdir(parents=True, exist_ok=True)
    rec = rr.script_setup(sink, application_id, recording_id=recording_id, default_blueprint=blueprint)
    log.info("rerun recording %s (%s): %s", application_id, rec.get_recording_id(), _sink_description(sink))
    return rec


def _sink_description(sink: argparse.Namespace) -> str:
    # The precedence of rr.script_setup.
    if sink.stdout:
        return "streaming to stdout"
    if sink.serve:
        return "serving gRPC and a web viewer"
    if sink.connect:
        return f"connected to {sink.url or 'the default viewer address'}"
    return f"saving to {sink.save}"
