"""`handmap bench mapper --json` as a user runs it: every field, values that make sense (no timing threshold)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph  # the CLI as a subprocess


def test_bench_mapper_json_has_every_field(tmp_path) -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "shared.apps.cli.main",
            "bench",
            "mapper",
            "--hand",
            "allegro",
            "--mode",
            "distance",
            "--frames",
            "300",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env={**__import__("os").environ, "HANDMAP_CACHE_DIR": str(tmp_path)},
    )
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert {
        "hand",
        "mode",
        "frames",
        "compute_us",
        "ik_frames",
        "ik_compute_us",
        "contact_gap_mm",
        "joint_phase_error_max_rad",
        "max_joint_step_rad",
    } <= set(data)
    assert data["hand"] == "allegro" and data["mode"] == "distance" and data["frames"] == 300
    assert set(data["compute_us"]) == {"median", "p99", "max"}
    assert 0 < data["compute_us"]["median"] <= data["compute_us"]["p99"] <= data["compute_us"]["max"]
    assert 0 < data["ik_frames"] <= 300
    assert set(data["ik_compute_us"]) == {"median", "p99", "max"}
    assert 0 < data["ik_compute_us"]["median"] <= data["ik_compute_us"]["p99"] <= data["ik_compute_us"]["max"]
    assert set(data["contact_gap_mm"]) == {"index", "middle", "ring"}
    assert data["joint_phase_error_max_rad"] == 0.0
