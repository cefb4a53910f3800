"""`handmap hands workspace PH TH` as a user runs it: build, then load from the cache; bad hands are errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph  # the CLI as a subprocess


def handmap(cache, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "HANDMAP_CACHE_DIR": str(cache)}
    return subprocess.run(
        [sys.executable, "-m", "shared.apps.cli.main", *args], capture_output=True, text=True, timeout=300, env=env
    )


def test_workspace_builds_then_loads_from_the_cache(tmp_path) -> None:
    first = handmap(tmp_path, "hands", "workspace", "paradigmatic", "allegro", "--json")
    assert first.returncode == 0, first.stderr
    built = json.loads(first.stdout)
    assert built["from_cache"] is False and built["primary"] == "paradigmatic" and built["target"] == "allegro"
    assert built["cache_path"].startswith(str(tmp_path)) and os.path.isfile(built["cache_path"])
    assert built["build_seconds"] > 0  # timed (the speed itself: `handmap bench`, not a test bound)
    assert [p["finger"] for p in built["pairs"]] == ["index", "middle", "ring"]
    for p in built["pairs"]:
        assert p["ph_hull_volume_cm3"] > 0 and p["th_hull_volume_cm3"] > 0 and p["b"] > 0
        assert p["ph_voxels"] > 0 and p["th_voxels"] > 0
        assert p["th_closest_approach_mm"] < 0.1  # every Allegro finger can touch the thumb
    second = handmap(tmp_path, "hands", "workspace", "paradigmatic", "allegro", "--json", "--no-reach")
    assert second.returncode == 0, second.stderr
    loaded = json.loads(second.stdout)
    assert loaded["from_cache"] is True and loaded["key"] == built["key"]
    assert loaded["build_seconds"] == built["build_seconds"]  # the cached build's own figure, not a new build
    assert [p["b"] for p in loaded["pairs"]] == [p["b"] for p in built["pairs"]]
    text = handmap(tmp_path, "hands", "workspace", "paradigmatic", "allegro", "--no-reach")
    assert text.returncode == 0 and "loaded from the cache" in text.stdout


def test_workspace_bad_hands_are_errors(tmp_path) -> None:
    out = handmap(tmp_path, "hands", "workspace", "paradigmatic", "no_such_hand")
    assert out.returncode == 2 and "unknown hand 'no_such_hand'" in out.stderr and "Traceback" not in out.stderr
    out = handmap(tmp_path, "hands", "workspace", "allegro", "paradigmatic")
    assert out.returncode == 2 and "PH must be a primary hand" in out.stderr
