"""Recording for real: the recorder service writes every stream; a recorder killed mid-session leaves a file that
`handmap recover` turns into a readable one; replay --verify re-maps it bit for bit."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from shared.apps.launch.graph import Graph
from shared.wire.messages import Control, JointCommand, ServiceStatus
from shared.wire.recording.reader import decode_recorded, iter_recorded, session_info
from shared.wire.transport.channels import Outlet
from tests.support import Inbox, Lines, graph_settings, handmap

pytestmark = pytest.mark.graph

SERVICES = ["router", "source", "recorder", "mapper-allegro", "sim-allegro"]


def written(status: Inbox, after_ns: int, at_least: int = 1):
    """A recorder status stamped after `after_ns` that counts at least `at_least` messages written."""
    return status.wait_for(lambda s: s.header.stamp_ns > after_ns and s.counters.get("messages_written", 0) >= at_least)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A tip-to-tip session at 300 Hz, and a recorder SIGKILLed once it has been writing for a second (then
    restarted, and stopped once the new one has written 1000 messages)."""
    out = tmp_path_factory.mktemp("session")
    settings = graph_settings("rec", HANDMAP_RATE="300", HANDMAP_PAUSED="1", HANDMAP_OUT_DIR=str(out))
    lines = Lines()
    graph = Graph(services=SERVICES, settings=settings, output=lines)
    with graph:
        status = Inbox(ServiceStatus)
        sub = graph.session.declare_subscriber(graph.keys.status("recorder"), status)
        control = Outlet(graph.session, graph.keys.control, "test", latest_value=False)
        started = time.time_ns()
        control.put(Control(action=Control.START, scenario="tip_to_tip"))
        # Two statuses (one a second) that count written messages: chunks close every 50 ms of writing, so
        # the file holds closed chunks by then, whatever the machine's speed.
        first = written(status, started)
        assert first is not None, lines.tail()
        assert written(status, first.header.stamp_ns, first.counters["messages_written"] + 1) is not None
        os.kill(graph.supervisor.pid("recorder"), signal.SIGKILL)
        assert graph.alive.wait("recorder", 60, present=False)
        dead_ns = time.time_ns()  # its token has gone: it wrote nothing after this
        assert graph.alive.wait("recorder", 120), lines.tail()
        assert written(status, dead_ns, 1000) is not None, lines.tail()
        control.put(Control(action=Control.STOP))
        sub.undeclare()
    assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), (graph.exit_codes, lines.tail(30))
    return {"out": out, "dead_ns": dead_ns, "lines": list(lines)}


def test_the_killed_recorders_file_is_unreadable_until_recovered(recorded: dict, tmp_path: Path) -> None:
    broken = recorded["out"] / "session.1.mcap"
    assert broken.is_file(), "the restarted recorder must keep its predecessor's file"
    with broken.open("rb") as f, pytest.raises(Exception):  # noqa: B017 (any reader error: no footer)
        make_reader(f).get_summary().statistics  # noqa: B018
    fixed = tmp_path / "fixed.mcap"
    run = handmap("recover", str(broken), str(fixed))
    assert run.returncode == 0, run.stderr
    info = session_info(fixed)
    ph = "handmap/" + info.session.get("session", "") + "/ph/joints"
    assert info.channels[ph]["messages"] > 0
    # All but the chunk open at the kill: a gap-free run of the source's frames from its first, nothing after the
    # recorder died. (How much was lost is printed: it depends on the machine's speed.)
    seqs = [decode_recorded(r).header.seq for r in iter_recorded(fixed, [ph])]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "recovered frames are not a gap-free run"
    assert info.end_ns < recorded["dead_ns"]
    print(f"recorder SIGKILL: {(recorded['dead_ns'] - info.end_ns) / 1e6:.1f} ms before its token went, lost")


def test_the_restarted_recorder_is_stopped_once_and_in_order(recorded: dict) -> None:
    # A restarted child's parent is the launcher's watcher thread; its parent-death signal must not fire before
    # the launcher's own ordered stop (it did, as a second SIGTERM ahead of the others).
    stops = [line for line in recorded["lines"] if line.startswith("recorder|") and "received SIGTERM" in line]
    assert len(stops) == 1, stops


def test_every_channel_decodes_with_its_schema(recorded: dict) -> None:
    path = recorded["out"] / "session.mcap"
    counts: dict[str, int] = {}
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert decoded is not None
    kinds = {t.split("/", 2)[2] for t in counts}
    assert {"ph/joints", "th/allegro/command", "th/allegro/mapping", "th/allegro/state", "th/allegro/tf"} <= kinds
    assert counts[next(t for t in counts if t.endswith("ph/joints"))] > 0


def test_replay_verify_finds_no_mismatch_on_a_fresh_recording(recorded: dict) -> None:
    run = handmap("replay", str(recorded["out"] / "session.mcap"), "--verify", "--json")
    assert run.returncode == 0, run.stdout + run.stderr
    out = json.loads(run.stdout)
    assert out["frames"] > 0 and out["mismatches"] == 0 and out["max_abs_diff_rad"] == 0.0


def test_recover_refuses_what_is_not_an_mcap(tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    run = handmap("recover", str(junk), str(tmp_path / "out.mcap"))
    assert run.returncode == 2 and "not an MCAP" in run.stderr and "Traceback" not in run.stderr
    run = handmap("recover", str(tmp_path / "missing.mcap"), str(tmp_path / "out.mcap"))
    assert run.returncode == 2 and "no such file" in run.stderr


EXAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "example" / "session.mcap"


def test_replay_verify_finds_no_mismatch_on_the_example_session() -> None:
    """The session shipped in the repo re-maps bit for bit with today's mapper (regenerate it when the mapping
    changes on purpose: `handmap run --seconds 2 --rate 200 --out recordings/example`)."""
    run = handmap("replay", str(EXAMPLE), "--verify", "--json")
    assert run.returncode == 0, run.stdout + run.stderr
    out = json.loads(run.stdout)
    assert out["frames"] >= 300 and out["mismatches"] == 0 and out["unverifiable"] == 0


def test_a_replay_at_ten_times_speed_is_mapped_again_and_verifies(tmp_path: Path) -> None:
    """The example session republished at 10× into a live graph: every frame arrives and is recorded, the mapper
    maps them again (the newest when it is free: how many depends on the machine's load), and the new recording
    re-maps bit for bit."""
    settings = graph_settings("replay", HANDMAP_OUT_DIR=str(tmp_path))
    original = session_info(EXAMPLE)

    def count(info, suffix: str) -> int:
        return next(v["messages"] for k, v in info.channels.items() if k.endswith(suffix))

    frames = count(original, "ph/joints")
    with Graph(services=["router", "mapper-allegro", "sim-allegro", "recorder"], settings=settings) as graph:
        status, commands = Inbox(ServiceStatus), Inbox(JointCommand)
        subs = [
            graph.session.declare_subscriber(graph.keys.status("recorder"), status),
            graph.session.declare_subscriber(graph.keys.command("allegro"), commands),
        ]
        run = handmap(
            "replay",
            str(EXAMPLE),
            "--speed",
            "10",
            "--session",
            settings["HANDMAP_SESSION"],
            "--connect",
            f"tcp/127.0.0.1:{settings['HANDMAP_ROUTER_PORT']}",
        )
        assert run.returncode == 0, run.stderr
        replayed = time.time_ns()
        # Every frame has been through the router: the mapper holds (a stale command once no frame has come for
        # 50 ms); then a status of the recorder's, which gets the same frames, from after that.
        held = commands.wait_for(lambda c: c.stale and c.header.stamp_ns > replayed)
        assert held is not None, "the mapper did not hold after the replay"
        assert status.wait_for(lambda s: s.header.stamp_ns > held.header.stamp_ns) is not None
        for sub in subs:
            sub.undeclare()
    again = session_info(tmp_path / "session.mcap")
    assert count(again, "ph/joints") == frames
    assert count(again, "/command") > 0
    verify = handmap("replay", str(tmp_path / "session.mcap"), "--verify", "--json")
    out = json.loads(verify.stdout)
    # Every mapping the replay produced is accounted for: verified against its command, or without one. Commands
    # are a latest-value stream, so on a loaded machine some are dropped (a held repeat may still bring the frame's
    # command, or not: under two CPU hogs 1 of 25 mappings had no command recorded, and the mapping after a lost
    # command cannot be verified: no warm start). The verified ones re-map bit for bit.
    recorded = [decode_recorded(r) for r in iter_recorded(tmp_path / "session.mcap") if r.topic.endswith("/command")]
    mapped = len({(c.lineage.source_seq, c.lineage.source_stamp_ns) for c in recorded})
    assert 0 < out["frames"] <= mapped and out["mismatches"] == 0, (out, mapped)
    assert out["frames"] + out["unmatched"] + out["unverifiable"] == count(again, "/mapping"), out
