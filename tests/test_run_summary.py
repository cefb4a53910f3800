"""The readable summary of `handmap run` explains itself: a key under each table, no `None`, frame counts under a
frames header, published and recorded counts that add up or say why not, and what ran. In process, on a summary
as the metrics logger and the run write it (no graph)."""

from __future__ import annotations

import argparse
import contextlib
import copy
import io

import pytest

from shared.apps.cli.run_cmd import KEYS, describe_scenario, grasp_figures, print_summary, scenario_played

RATES = {
    "ph/joints": {"requested": 500.0, "achieved": 500.0, "jitter_p99_us": 120.0, "messages": 7000, "held": 0},
    "th/allegro/command": {
        "requested": 500.0,
        "achieved": 499.0,
        "jitter_p99_us": 300.0,
        "messages": 6990,
        "held": 3,
        "ends_held": True,
    },
    "th/allegro/state": {"requested": None, "achieved": 100.0, "jitter_p99_us": 900.0, "messages": 1400, "held": 0},
}
TIP = {
    "ph_touch_frames": 250,
    "gap_command_mm_min": 1.2,
    "gap_command_mm_mean": 3.4,
    "gap_sim_mm_min": 2.0,
    "gap_sim_mm_mean": 4.0,
    "gap_sim_mm_max": 6.0,
}
SUMMARY = {
    "latency_us": {"end_to_end": {"p50": 900.0, "p99": 2000.0, "max": 3000.0}},
    "rates_hz": RATES,
    "drops": 0,
    "drops_by_stream": {},
    "rejected": 0,
    "mapping": {
        "allegro": {
            "index": {"joint_error_rad": 1.869, "cartesian_error_norm": 0.49, **TIP},
            "middle": {"joint_error_rad": None, "cartesian_error_norm": 0.54},
        }
    },
    "overload": {
        "overloaded": [],
        "superseded_frames": {"allegro": 2},
        "stale_holds": {"allegro": 0},
        "stale_holds_at_end": {"allegro": 1},
        "decimated_frames": {},
        "late_source_ticks": None,  # a keypoint source: it does not tick
        "cpu_percent": {"source": 20.0},
    },
    "published": {"ph/joints": 7000, "th/allegro/command": 6992},
    "recorded": {"ph/joints": 7000, "th/allegro/command": 6993},
    "scenario": {"name": "tip_to_tip", "length_s": 14.0, "return_s": 0.0, "played_s": 14.0, "repeats": 1.0},
    "files": {"mcap": "/tmp/x/session.mcap"},
}


def readable(summary: dict) -> list[str]:
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        print_summary(summary, argparse.Namespace())
    return text.getvalue().splitlines()


def test_every_table_has_its_key_and_nothing_prints_none() -> None:
    lines = readable(SUMMARY)
    keys = [line.strip().removeprefix("key: ") for line in lines if line.strip().startswith("key: ")]
    assert keys == [KEYS[k] for k in ("latency", "streams", "counts", "published", "quality", "tips")]
    latency = lines.index("latency [µs]            p50      p99      max")
    assert lines[latency + 2] == f"  key: {KEYS['latency']}"  # under its table: the header, a row, the key
    assert "None" not in "\n".join(lines)
    assert "late source ticks" not in "\n".join(lines)  # not a ticking source: left out, not "None"
    assert any("allegro middle" in line and "n/a" in line for line in lines)


def test_frame_counts_sit_under_a_frames_header_and_millimetres_under_mm() -> None:
    lines = readable(SUMMARY)
    header = next(line for line in lines if line.startswith("tip to tip"))
    assert "PH touching [frames]" in header and "TH command min/mean [mm]" in header
    assert next(line for line in lines if line.startswith("PH frames ")) == "PH frames 7000 (14 s at 500 Hz)"


def test_published_and_recorded_counts_add_up_or_say_why() -> None:
    lines = readable(SUMMARY)
    assert "published/recorded: ph/joints 7000/7000, th/allegro/command 6992/6993" in lines
    notes = [line.strip() for line in lines if line.startswith("    th/allegro/command")]
    assert notes == ["th/allegro/command: 1 sent after its publisher's last status (held repeats of the last command)"]
    fewer = copy.deepcopy(SUMMARY)
    fewer["recorded"]["th/allegro/command"] = 6980
    assert "th/allegro/command: 12 not recorded (latest-value: a newer one replaced it)" in [
        line.strip() for line in readable(fewer)
    ]


def test_the_session_end_is_no_stale_hold() -> None:
    line = next(line for line in readable(SUMMARY) if line.startswith("PH frames mapped per hand"))
    assert line == "PH frames mapped per hand: allegro: 2 superseded, 0 stale holds"


def test_the_summary_says_what_ran() -> None:
    once = scenario_played("tip_to_tip", None)
    assert once == {"name": "tip_to_tip", "length_s": 14.0, "return_s": 0.0, "played_s": 14.0, "repeats": 1.0}
    assert describe_scenario(once) == "tip_to_tip (14 s) once"
    sphere = scenario_played("sphere", 9.5)
    assert sphere["repeats"] == pytest.approx(2.0)  # 4 s closing, then 1.5 s back and 4 s closing again
    assert describe_scenario(sphere) == "sphere (4 s, 1.5 s back to its start) 2.00 times"
    assert "played: tip_to_tip (14 s) once, 14 s" in readable(SUMMARY)


def test_a_sphere_run_says_whether_the_grasp_happened() -> None:
    summary = {
        "object_contacts": {
            "allegro": {
                "states": 400,
                "fingers": {"thumb": {"states": 50, "first_s": 2.0}, "index": {"states": 80, "first_s": 1.9}},
                "most_at_once": ["thumb", "index"],
            }
        }
    }
    args = argparse.Namespace(scenario="sphere", hand=["allegro"], hand_sides={"allegro": "right"})
    grasp = grasp_figures(summary, args)["allegro"]
    assert grasp == {
        "grasped": False,
        "needs": ["thumb", "index", "middle", "ring"],
        "at_once": ["thumb", "index"],
        "touched": ["thumb", "index"],
        "never": ["middle", "ring"],
    }
    args.scenario = "cylinder"  # the pinch needs the thumb and the index only
    assert grasp_figures(summary, args)["allegro"]["grasped"] is True
    args.scenario = "tip_to_tip"
    assert grasp_figures(summary, args) is None


def status(service: str, now_s: float, **counters: float):
    from shared.wire.messages import ServiceStatus

    msg = ServiceStatus(service=service, started_ns=1)
    msg.header.stamp_ns = int(now_s * 1e9)
    for name, value in counters.items():
        msg.counters[name] = value
    return msg


def test_progress_is_one_line_that_moves(capsys: pytest.CaptureFixture[str]) -> None:
    """Each line has every count at once — frames and their rate, recorded, rejected, time left — from the
    newest status of each service; into a pipe, a line every 5 s of a 20 s run (not one per status, which
    alternated between the source's and the recorder's counts), on a terminal one line redrawn in place."""
    from shared.apps.cli.run_cmd import PROGRESS_EVERY_S, Progress

    progress = Progress(None, seconds=20.0, quiet=False, tty=False)
    for t in range(21):  # a status a second from each, at different times within the second
        progress.add(status("source", t, frames_published=500 * t), t + 0.1)
        progress.add(status("recorder", t, messages_written=1400 * t), t + 0.6)
        for half in (0.0, 0.5):
            progress.show(t + half)
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 20 / PROGRESS_EVERY_S == 4
    assert " ".join(lines[0].split()) == "5.0 s 2500 frames at 500 Hz 7000 recorded 0 rejected 15 s left"
    assert lines[-1].split()[-1] == "finishing"
    terminal = Progress(None, seconds=20.0, quiet=False, tty=True)
    terminal.add(status("source", 0.0, frames_published=0), 0.0)
    terminal.show(0.5)
    terminal.show(1.0)
    out = capsys.readouterr().err
    assert out.count("\r") == 2 and "\n" not in out  # redrawn in place
