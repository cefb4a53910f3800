"""Overload is a result: a run the machine cannot hold names the streams below 95 % of their requested rate (first
line of the readable summary, `overloaded` in the JSON) and still exits 0. No wall-clock threshold: the test only
checks that the report agrees with the run's own figures."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import subprocess
import sys

import pytest

from shared.algorithms.figures.overload import OVERLOAD_SHARE, overload_report, warning_line
from shared.apps.cli.run_cmd import print_summary

CLI = [sys.executable, "-m", "shared.apps.cli.main"]
ABSURD_RATE = 2000  # Hz, the CLI's ceiling: one Python mapper per hand cannot map every frame at it with observers


def test_report_names_the_streams_below_their_requested_rate_and_the_busiest_process() -> None:
    rates = {
        "ph/joints": {"requested": 1000.0, "achieved": 999.0},
        "th/allegro/command": {"requested": 1000.0, "achieved": 800.0},
        "th/allegro/state": {"requested": None, "achieved": 100.0},
        "status/source": {"requested": 1.0, "achieved": 0.5},  # not a stream the source's rate drives
    }
    report = overload_report(rates, {"mapper-allegro": 97.0, "metrics": 40.0})
    assert report["overloaded"] == ["th/allegro/command"]
    assert report["saturated"] == ["mapper-allegro"]
    line = warning_line(report)
    assert line.startswith("OVERLOADED: th/allegro/command 800 of 1000 Hz") and "mapper-allegro 97 %" in line
    assert warning_line(overload_report({"ph/joints": {"requested": 10.0, "achieved": 10.0}}, {"x": 99.0})) is None


@pytest.mark.graph
def test_an_absurd_rate_is_reported_overloaded(tmp_path) -> None:
    proc = subprocess.run(
        [*CLI, "run", "--rate", str(ABSURD_RATE), "--seconds", "3", "--out", str(tmp_path / "session"), "--json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-4000:]  # a completed run: the numbers are the result
    summary = json.loads(proc.stdout)
    rates = summary["rates_hz"]
    below = sorted(
        name
        for name in ("ph/joints", "th/allegro/command", "th/allegro/mapping")
        if rates[name]["achieved"] < OVERLOAD_SHARE * rates[name]["requested"]
    )
    assert "th/allegro/command" in below, rates  # the mapper cannot keep up at this rate
    assert summary["overloaded"] == below
    report = summary["overload"]
    assert report["saturated"] and set(report["cpu_percent"]) >= {"source", "mapper-allegro", "recorder", "metrics"}
    assert report["superseded_frames"]["allegro"] > 0
    # The published counts hold after an overloaded run too: every reliable message is in the recording.
    for stream in ("ph/joints", "th/allegro/mapping"):
        assert summary["recorded"][stream] == summary["published"][stream], stream
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        print_summary(summary, argparse.Namespace())
    first = text.getvalue().splitlines()[0]
    assert first.startswith("OVERLOADED: ") and "th/allegro/command" in first
