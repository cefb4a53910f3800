"""`handmap bench ros2` runs the real ros2 service and a ROS 2 subscriber process briefly; its JSON has every
field, with values that hold whatever the machine's speed (the figures are the benchmark's output, not bounds)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph


def test_bench_ros2_counts_every_command_and_times_the_hop() -> None:
    command = [sys.executable, "-m", "shared.apps.cli.main", "bench", "ros2", "--rate", "200", "--seconds", "2"]
    run = subprocess.run([*command, "--json"], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    out = json.loads(run.stdout)
    assert out["cpu_latency_us"] == 0  # the service's default, as in a session
    (result,) = out["runs"]
    assert result["published"] == 400
    # Every command the service forwarded reached the subscriber (reliable); the Zenoh hop's latest-value QoS
    # may drop a few under load, and those are the only ones missing.
    assert result["lost_ros"] == 0
    assert result["received"] + result["lost"] == result["published"] and result["received"] > 0
    assert result["lost"] <= result["lost_zenoh"]
    latency = result["latency_us"]
    assert 0 < latency["p50"] <= latency["p99"] <= latency["max"] and math.isfinite(latency["max"])
    assert result["ros2_cpu_percent"] > 0
