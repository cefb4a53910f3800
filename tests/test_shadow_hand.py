"""A real third-party URDF, as downloaded, with no edit: `hands init` proposes the folder, `hands check` passes it
(warnings only: what the simulator patches), `handmap run` drives the simulated Shadow hand through the whole
graph, and the simulated thumb meets each finger the primary hand touches within 2 mm of the closest the
kinematics allow. That last figure is taken in lock-step (the evaluation's runner, the same nodes): in the
real-time graph it depends on the simulator keeping up with the wall clock, and beside two CPU burners the
simulated hand lagged its commands by more than the pinch's 0.5 s hold (a finger 21-26 mm short)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.figures.quality import Quality
from shared.algorithms.mapping.reach import closest_approach
from shared.algorithms.simulation import SimulatedHand
from shared.apps.evaluation.metrics import tip_contacts
from shared.apps.evaluation.runner import run_named
from shared.models.hands import load_hand
from tests.support import handmap

pytestmark = pytest.mark.graph

SHADOW_URDF = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_right.urdf"
TOUCH_M = 1e-3  # [m] two fingers' shapes this close touch (the simulator's TOUCH_DISTANCE)
SLACK_MM = 2.0  # the contract: simulated tips within this of the closest approach


def test_shadow_from_its_urdf_to_a_simulated_pinch(tmp_path: Path) -> None:
    folder = tmp_path / "shadow"
    init = handmap("hands", "init", str(SHADOW_URDF), "--out", str(folder), "--json")
    assert init.returncode == 0, init.stderr
    check = handmap("hands", "check", str(folder), "--json")
    assert check.returncode == 0, check.stdout + check.stderr  # WARN at most
    out = tmp_path / "session"
    argv = ["run", "--hand", str(folder), "--seconds", "8", "--rate", "200", "--out", str(out), "--json"]
    run = subprocess.run(
        [sys.executable, "-m", "shared.apps.cli.main", *argv],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-4000:]
    summary = json.loads(run.stdout)
    (hand,) = summary["mapping"]
    th = load_hand(str(folder))
    touched = {f: v for f, v in summary["mapping"][hand].items() if v["sim_touch_states"]}
    assert {"index", "middle"} <= set(touched)  # 8 s of tip-to-tip: the index, then the middle finger
    trace = run_named(str(folder), "workspace", "tip_to_tip")
    contacts = tip_contacts(trace, Quality(load_hand("paradigmatic"), th))
    assert {c["finger"] for c in contacts if c["frames"]} == {"index", "middle", "ring", "little"}
    thumb, tips = th.fingers.index("thumb"), [th.tip_positions(q) for q in trace.q_sim]
    for c in contacts:
        reach_mm = closest_approach(th, c["finger"]).distance * 1e3
        if c["gap_sim_mm_min"] <= reach_mm + SLACK_MM:
            continue
        # The simulator's self-collision stops the fingers where their shapes meet (the Shadow hand's distal
        # meshes, thick around the tip points: 6.7 mm apart at the index's pinch): a touch, where the kinematics
        # alone would let the tip points meet.
        row = th.fingers.index(c["finger"])
        closest = int(np.argmin([np.linalg.norm(t[row] - t[thumb]) for t in tips]))
        assert _fingers_touch(th, trace.q_sim[closest], "thumb", c["finger"]), (c, reach_mm)
    log = (out / "services.log").read_text()
    assert "get small ones in simulation" in log and "get a 4 mm sphere" in log  # said, never silent


def _fingers_touch(hand, q, a: str, b: str) -> bool:
    """Whether any link of finger a is within TOUCH_M of any link of finger b at q, in the simulator's geometry."""
    import pybullet

    with SimulatedHand(hand) as sim:
        sim.reset(q)
        for la in sim.finger_links[a]:
            for lb in sim.finger_links[b]:
                kw = {"linkIndexA": la, "linkIndexB": lb, "physicsClientId": sim.client}
                if pybullet.getClosestPoints(sim.body, sim.body, TOUCH_M, **kw):
                    return True
    return False
