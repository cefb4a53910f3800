"""`handmap bench pipeline` runs the real graph briefly; its JSON has every field, with values that make sense
whatever the machine's speed (the figures themselves are the benchmark's output, not test bounds)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph


def test_bench_pipeline_json_has_every_field() -> None:
    command = [sys.executable, "-m", "shared.apps.cli.main", "bench", "pipeline", "--hand", "allegro"]
    command += ["--rate", "200", "--seconds", "2", "--floor-seconds", "1", "--json"]
    run = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout)
    assert out["rate_hz"] == 200 and out["seconds"] == 2
    for block in ("end_to_end_us",):
        assert set(out[block]) == {"p50", "p99", "max"}
    stages = {"source_to_mapper", "mapper_compute", "mapper_overhead", "mapper_to_sim", "end_to_end"}
    assert set(out["stages_us"]) == stages
    for key in ("floor_two_hop_us", "mapper_compute_us", *(f"stages_us.{s}" for s in stages)):
        block = out
        for part in key.split("."):
            block = block[part]
        assert set(block) >= {"p50", "p99"}
        assert 0 < block["p50"] <= block["p99"] and math.isfinite(block["p99"]), (key, block)
    assert math.isfinite(out["ratio_p50"]) and out["ratio_p50"] > 0
    assert out["achieved_hz"]["ph/joints"] > 0 and out["achieved_hz"]["th/allegro/command"] > 0
    assert isinstance(out["drops"], int) and out["drops"] >= 0
    assert 0.0 <= out["queueing"]["share"] <= 1.0  # a share of the PH frames
    assert out["queueing"]["source_to_mapper_unqueued_us"]["p50"] > 0
    assert out["exit_codes"] == dict.fromkeys(out["exit_codes"], 0)
