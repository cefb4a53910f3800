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

from shared.launch.graph import Graph
from shared.messages import Control
from shared.recording.reader import session_info
from shared.transport.channels import Outlet
from tests.support import graph_settings, handmap

SERVICES = ["router", "source", "recorder", "mapper-allegro", "sim-allegro"]


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """A 2 s tip-to-tip session at 300 Hz, and a recorder SIGKILLed 1.5 s into it (then restarted)."""
    out = tmp_path_factory.mktemp("session")
    settings = graph_settings("rec", HANDMAP_RATE="300", HANDMAP_PAUSED="1", HANDMAP_OUT_DIR=str(out))
    lines: list[str] = []
    graph = Graph(services=SERVICES, settings=settings, output=lambda n, line: lines.append(f"{n}| {line}"))
    with graph:
        control = Outlet(graph.session, graph.keys.control, "test", latest_value=False)
        control.put(Control(action=Control.START, scenario="tip_to_tip"))
        time.sleep(1.5)
        killed_ns = time.time_ns()
        os.kill(graph.supervisor.pid("recorder"), signal.SIGKILL)
        assert graph.alive.wait("recorder", 10, present=False)
        assert graph.alive.wait("recorder", 60), "\n".join(lines[-20:])
        time.sleep(1.0)
        control.put(Control(action=Control.STOP))
        time.sleep(0.3)
    assert graph.exit_codes == dict.fromkeys(graph.exit_codes, 0), (graph.exit_codes, "\n".join(lines[-30:]))
    return {"out": out, "killed_ns": killed_ns, "lines": lines}


def test_the_killed_recorders_file_is_unreadable_until_recovered(recorded: dict, tmp_path: Path) -> None:
    broken = recorded["out"] / "session.1.mcap"
    assert broken.is_file(), "the restarted recorder must keep its predecessor's file"
    with broken.open("rb") as f, pytest.raises(Exception):  # noqa: B017 (any reader error: no footer)
        make_reader(f).get_summary().statistics  # noqa: B018
    fixed = tmp_path / "fixed.mcap"
    run = handmap("recover", str(broken), str(fixed))
    assert run.returncode == 0, run.stderr
    info = session_info(fixed)
    assert info.channels["handmap/" + info.session.get("session", "") + "/ph/joints"]["messages"] > 100
    # All but the chunk open at the kill: chunks close every 50 ms, so the data ends within ~100 ms of the kill.
    lost_ms = (recorded["killed_ns"] - info.end_ns) / 1e6
    print(f"recorder SIGKILL: {lost_ms:.1f} ms of data lost after recover")
    assert -5 < lost_ms < 100, lost_ms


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
    assert counts[next(t for t in counts if t.endswith("ph/joints"))] > 100


def test_replay_verify_finds_no_mismatch_on_a_fresh_recording(recorded: dict) -> None:
    run = handmap("replay", str(recorded["out"] / "session.mcap"), "--verify", "--json")
    assert run.returncode == 0, run.stdout + run.stderr
    out = json.loads(run.stdout)
    assert out["frames"] > 100 and out["mismatches"] == 0 and out["max_abs_diff_rad"] == 0.0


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
    """The example session republished at 10× into a live graph: its frames keep their relative timing (scaled),
    the mapper maps them again, and the new recording re-maps bit for bit."""
    settings = graph_settings("replay", HANDMAP_OUT_DIR=str(tmp_path))
    services = ["router", "mapper-allegro", "sim-allegro", "recorder"]
    with Graph(services=services, settings=settings, output=lambda *_: None):
        started = time.monotonic()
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
        wall = time.monotonic() - started
        assert run.returncode == 0, run.stderr
        time.sleep(0.5)
    original, again = session_info(EXAMPLE), session_info(tmp_path / "session.mcap")

    def count(info, suffix: str) -> int:
        return next(v["messages"] for k, v in info.channels.items() if k.endswith(suffix))

    assert count(again, "ph/joints") == count(original, "ph/joints")
    # Frames at 2 kHz: the mapper maps the newest when it is free (on a loaded 2-core machine, 1 in 5 or fewer).
    assert count(again, "/command") > 0.1 * count(original, "ph/joints")
    assert wall < original.duration_s  # 10× faster than recorded, start-up included
    verify = handmap("replay", str(tmp_path / "session.mcap"), "--verify", "--json")
    out = json.loads(verify.stdout)
    # Every command the replay produced is checked; how many there are depends on the machine's load (above).
    assert out["frames"] > 0.1 * count(original, "ph/joints") - 10 and out["mismatches"] == 0, out
