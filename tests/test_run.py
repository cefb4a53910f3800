"""`handmap run`, the main job, for real: the whole graph as processes, a recording, Rerun views and a summary
that agrees with the recorded messages. Rates and latencies are checked for consistency, not for speed."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory
from rerun.chunk import RrdReader

from shared.wire.messages import Control, HandState
from shared.wire.recording.reader import decode_recorded, iter_recorded

pytestmark = pytest.mark.graph

SECONDS = 4.0
RATE = 300


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("run") / "session"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "shared.apps.cli.main",
            "run",
            "--seconds",
            str(SECONDS),
            "--rate",
            str(RATE),
            "--out",
            str(out),
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return {"out": out, "summary": json.loads(proc.stdout), "stderr": proc.stderr}


def test_summary_is_complete(run: dict) -> None:
    s = run["summary"]
    for stage in ("source_to_mapper", "mapper_compute", "mapper_to_sim", "end_to_end"):
        v = s["latency_us"][stage]
        assert 0 < v["p50"] <= v["p99"] <= v["max"], (stage, v)
    ph = s["rates_hz"]["ph/joints"]
    assert ph["requested"] == RATE and ph["achieved"] > 0 and ph["messages"] > 0
    assert ph["jitter_p99_us"] >= 0
    # The stale commands a mapper repeats once the source has stopped are counted apart ("held"), so they do not
    # stretch the command stream's span.
    cmd = s["rates_hz"]["th/allegro/command"]
    assert cmd["achieved"] > 0 and cmd["messages"] > 0 and cmd["held"] >= 0, cmd
    # Commands are latest-value (dropped when congested, by design); every other stream is reliable.
    reliable = {k: v for k, v in s["drops_by_stream"].items() if not k.endswith("/command")}
    assert reliable == {} and s["rejected"] == 0, (s["drops_by_stream"], s["rejected"])
    assert s["drops"] == sum(s["drops_by_stream"].values())
    assert set(s["mapping"]["allegro"]) == {"index", "middle", "ring"}
    for name in ("mcap", "rrd", "summary"):
        assert Path(s["files"][name]).is_file(), name
    assert json.loads((run["out"] / "summary.json").read_text())["latency_us"] == s["latency_us"]


def test_every_recorded_channel_decodes_with_its_schema(run: dict) -> None:
    counts: dict[str, int] = {}
    with (run["out"] / "session.mcap").open("rb") as f:
        for _, channel, _, decoded in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            assert decoded is not None, channel.topic
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    kinds = {t.split("/", 2)[2] for t in counts}
    assert {"ph/joints", "th/allegro/command", "th/allegro/mapping", "th/allegro/state"} <= kinds
    # The metrics logger and the recorder get the same reliable stream: the summary counts what was recorded.
    assert counts["handmap/run/ph/joints"] == run["summary"]["rates_hz"]["ph/joints"]["messages"]


def test_the_recording_starts_with_the_runs_start(run: dict) -> None:
    """Not with the paused lead-in: the first message written is the START, a primary-hand message or a mapper's
    output just after it (the observer takes the publishers' batches before the messages sent one by one, and its
    channels one after another: the first frames and what the mapper made of them may come before the START), and
    nothing of the simulator's idle states before it; the START is in the recording."""
    records = iter_recorded(run["out"] / "session.mcap")
    first = next(records)
    starts = tuple(f"handmap/run/{k}" for k in ("control", "ph/", "th/allegro/command", "th/allegro/mapping"))
    assert first.topic.startswith(starts), first.topic
    if first.topic.endswith("/control"):
        assert decode_recorded(first).action == Control.START
    else:
        start = next(r for r in records if r.topic == "handmap/run/control")
        assert decode_recorded(start).action == Control.START


def test_rrd_holds_the_hands_gains_and_latencies(run: dict) -> None:
    entities = set(RrdReader(str(run["out"] / "session.rrd")).store().schema().entity_paths())
    expected = {
        "/hands/paradigmatic/joints",
        "/hands/allegro/joints",
        "/hands/allegro/tip_targets",
        "/gains/allegro",  # one series per finger
        "/latency/stages/allegro",  # one series per stage
        "/latency/typical/allegro",  # end-to-end p50 / p90
        "/latency/worst/allegro",  # end-to-end p99 / max
        "/contact_force/allegro",
        "/rates/ph/joints",
    }
    assert expected <= entities, expected - entities


def test_latency_figures_agree_with_the_recorded_receipts(run: dict) -> None:
    """The end-to-end figures, recomputed from the receipts inside the recorded state messages."""
    e2e = []
    for rec in iter_recorded(run["out"] / "session.mcap"):
        if rec.topic.endswith("/state"):
            state = decode_recorded(rec)
            assert isinstance(state, HandState)
            e2e += [(r.received_ns - r.lineage.source_stamp_ns) / 1e3 for r in state.receipts]
    summary = run["summary"]["latency_us"]["end_to_end"]
    assert e2e and min(e2e) > 0
    assert summary["p50"] == pytest.approx(float(np.percentile(e2e, 50)), rel=0.05)
    assert summary["max"] == pytest.approx(max(e2e), rel=0.05)


def test_recorded_message_counts_equal_what_the_publishers_counted(run: dict) -> None:
    """Read back from the MCAP: every PH frame the source published and every mapping info the mapper published
    is in the file — their sequence numbers run from 1 without a gap, up to at least what the publishers' last
    status counted (`published`: a status comes once a second, so it may lag the last messages) — and commands,
    a latest-value stream, are in it at most once each."""
    published = run["summary"]["published"]
    assert set(published) == {"ph/joints", "th/allegro/command", "th/allegro/mapping"}
    seqs: dict[str, list[int]] = {}
    for r in iter_recorded(run["out"] / "session.mcap"):
        seqs.setdefault(r.topic.split("/", 2)[2], []).append(r.sequence)
    for stream, n in published.items():
        got = sorted(seqs.get(stream, []))
        assert n > 0 and got, (stream, n)
        assert len(set(got)) == len(got), f"{stream}: a message recorded twice"
        if stream.endswith("/command"):  # dropped rather than queued when the link is congested
            assert got[-1] >= n, (stream, n, got[-1])
        else:  # the reliable streams: every message
            assert got == list(range(1, got[-1] + 1)) and got[-1] >= n, (stream, n, len(got), got[-1])
    assert run["summary"]["overloaded"] == [] or run["summary"]["overload"]["streams"]
