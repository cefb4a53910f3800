"""`handmap run --hand ./folder`: a hand that is neither built in nor on HANDMAP_HANDS_PATH runs through the whole
graph, given by a path relative to the caller's directory (the services run elsewhere), with services named after
its folder, and the summary reports its tip-to-tip gaps while the PH tips touch, commanded and simulated. The hand
is mapped below the source's rate (`--hand-rate`, given by the same path): its commands are judged by that rate."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.graph

ROOT = Path(__file__).resolve().parents[1]
GAP_FIELDS = (
    "ph_touch_frames",
    "gap_command_mm_min",
    "gap_command_mm_mean",
    "gap_command_mm_max",
    "sim_touch_states",
    "gap_sim_mm_min",
    "gap_sim_mm_mean",
    "gap_sim_mm_max",
)


def test_a_hand_by_relative_path_runs_through_handmap_run(tmp_path: Path) -> None:
    folder = tmp_path / "hands here" / "my allegro"
    shutil.copytree(ROOT / "hands" / "allegro", folder)
    toml = folder / "hand.toml"
    toml.write_text(toml.read_text().replace('name = "allegro"', 'name = "my_allegro"', 1))
    out = tmp_path / "session"
    args = ["run", "--hand", "hands here/my allegro", "--seconds", "3", "--mode", "joint", "--rate", "300"]
    args += ["--hand-rate", "hands here/my allegro=100"]
    proc = subprocess.run(
        [sys.executable, "-m", "shared.apps.cli.main", *args, "--out", str(out), "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,  # not the compose file's folder, where the services run
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    summary = json.loads(proc.stdout)
    assert set(summary["mapping"]) == {"my_allegro"}
    assert summary["rates_hz"]["th/my_allegro/state"]["messages"] > 0
    index = summary["mapping"]["my_allegro"]["index"]
    for name in GAP_FIELDS:
        assert name in index
    assert index["ph_touch_frames"] > 0 and index["sim_touch_states"] > 0
    assert index["gap_command_mm_min"] <= index["gap_command_mm_max"]
    assert index["gap_sim_mm_min"] <= index["gap_sim_mm_mean"] <= index["gap_sim_mm_max"]
    log = (out / "services.log").read_text()
    assert "mapper-my_allegro" in log and "sim-my_allegro" in log
    assert f"--hand {folder.resolve()}" in log or str(folder.resolve()) in log
    # Every third frame mapped, chosen by the frames' stamps; the others counted apart, not as superseded.
    for stream in ("command", "mapping"):
        assert summary["rates_hz"][f"th/my_allegro/{stream}"]["requested"] == 100
    # (mapping infos: one per mapped frame; the command count has the held commands after the source stops too)
    frames, mapped = summary["published"]["ph/joints"], summary["published"]["th/my_allegro/mapping"]
    decimated = summary["overload"]["decimated_frames"]["my_allegro"]
    assert 0 < mapped <= frames / 3 + 1 and decimated >= frames / 2, (frames, mapped, decimated)
    assert "at most 100 frames/s" in log
    # The recording carries the hand's folder: it verifies where the folder is not.
    shutil.rmtree(folder)
    check = subprocess.run(
        [sys.executable, "-m", "shared.apps.cli.main", "replay", str(out / "session.mcap"), "--verify", "--json"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert check.returncode == 0, check.stdout[-2000:] + check.stderr[-2000:]
    verified = json.loads(check.stdout)
    assert verified["frames"] > 0 and verified["mismatches"] == 0, verified
