"""`handmap hands list|show` as a user runs them: a real subprocess of the console script."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph  # the CLI as a subprocess


def handmap(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "shared.apps.cli.main", *args], capture_output=True, text=True, timeout=120
    )


def test_list_shows_the_five_hands() -> None:
    out = handmap("hands", "list", "--json")
    assert out.returncode == 0, out.stderr
    rows = {r["name"]: r for r in json.loads(out.stdout)}
    assert {"paradigmatic", "three_finger", "allegro", "dlr_hit2", "ubhand4"} <= set(rows)
    assert rows["paradigmatic"]["actuated"] == 20 and rows["paradigmatic"]["role"] == "primary"
    assert rows["dlr_hit2"]["joints"] == 20 and rows["dlr_hit2"]["actuated"] == 15
    assert rows["allegro"]["fingers"] == ["thumb", "index", "middle", "ring"]
    assert rows["ubhand4"]["approximation"] is True
    text = handmap("hands", "list")
    assert text.returncode == 0 and "three_finger" in text.stdout


def test_show_gives_joint_table_and_fingertips() -> None:
    out = handmap("hands", "show", "paradigmatic", "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert len(info["joint_table"]) == 20
    # SynGrasp zero pose, index tip (-24, 155, 0) mm in the SynGrasp palm frame = (24, 155, 0) in the hand frame
    assert info["tips_zero_m"]["index"] == [0.024, 0.155, 0.0]
    assert set(info["tips_mid_range_m"]) == {"thumb", "index", "middle", "ring", "little"}


def test_unknown_hand_is_an_error_not_a_traceback() -> None:
    out = handmap("hands", "show", "no_such_hand")
    assert out.returncode == 2
    assert "unknown hand 'no_such_hand'" in out.stderr and "Traceback" not in out.stderr


def test_init_then_check_as_a_user_runs_them(tmp_path) -> None:
    from pathlib import Path

    urdf = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_right.urdf"
    out = handmap("hands", "init", str(urdf), "--out", str(tmp_path / "shadow"), "--json")
    assert out.returncode == 0, out.stderr
    assert [f["name"] for f in json.loads(out.stdout)["fingers"]] == ["thumb", "index", "middle", "ring", "little"]
    check = handmap("hands", "check", str(tmp_path / "shadow"), "--json")
    assert check.returncode == 0, check.stderr
    assert json.loads(check.stdout)["status"] in ("PASS", "WARN")


def test_init_of_a_bad_urdf_and_check_of_a_broken_folder_exit_non_zero(tmp_path) -> None:
    bad = tmp_path / "bad.urdf"
    bad.write_text('<robot name="x"><link name="a"/></robot>')
    out = handmap("hands", "init", str(bad), "--out", str(tmp_path / "x"))
    assert out.returncode != 0 and "no revolute joints" in out.stderr and "Traceback" not in out.stderr
    (tmp_path / "broken").mkdir()
    (tmp_path / "broken" / "hand.toml").write_text("name = 1\n")
    check = handmap("hands", "check", str(tmp_path / "broken"))
    assert check.returncode == 1 and "FAIL" in check.stdout
