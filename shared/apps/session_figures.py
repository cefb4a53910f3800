"""A recorded session's figures computed again offline (`handmap sessions summary SESSION`): the metrics logger's
node fed the recording in lock-step (`shared.nodes.lockstep`), as the live logger was fed the session — the same
summary from the MCAP alone, on any machine (the hands are the recording's own)."""

from __future__ import annotations

from pathlib import Path

from shared.nodes.lockstep import LockStep
from shared.nodes.metrics import SCORE_RATE_HZ, MetricsNode
from shared.nodes.replay import RecordingPlayer
from shared.wire.recording.hands import RecordedHands
from shared.wire.recording.reader import iter_recorded, run_metadata, session_info
from shared.wire.transport.keys import Keys, th_stream

PLAY_RATE_HZ = 1000.0  # [Hz] the lock-step's rounds: the messages of each millisecond of the session at once


def session_figures(path: Path) -> dict:
    """The summary the metrics logger makes of the session recorded at `path` (a session.mcap)."""
    info = session_info(path)
    run = run_metadata(info)
    keys = Keys(info.session.get("session") or next(iter(info.channels)).split("/")[1])
    hands = RecordedHands(path)
    names = sorted({hs[0] for topic in info.channels if (hs := th_stream(topic)) is not None})
    locations = [str(hands.folder(name) or name) for name in names]
    primary = str(hands.folder("paradigmatic") or "paradigmatic")
    rate = run.get("rate_hz")
    requested = {"ph/joints": float(rate)} if rate else {}
    node = MetricsNode(keys, requested, primary, hands=locations, score_rate_hz=SCORE_RATE_HZ, mode=run.get("mode"))
    player = RecordingPlayer(iter_recorded(path), keys)
    graph = LockStep({"recording": player, "metrics": node}, PLAY_RATE_HZ)
    while not player.done:
        graph.step()
    return node.summary({"mcap": str(path)})
