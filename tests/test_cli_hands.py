"""`handmap hands list|show` as a user runs them: a real subprocess of the console script."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.graph  # the CLI as a subprocess


def handmap(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "shared.cli.main", *args], capture_output=True, text=True, timeout=120)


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
