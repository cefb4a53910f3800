"""Self-collision through the real graph: a `handmap run` session of dlr_hit2 on the random motion (the hand and
motion whose commands put fingers deepest into each other without the collision step), its MCAP read back, and
every command checked on the hand's collision model (capsules containing the URDF's shapes, so a pair clear in
the model is clear on the URDF): no pair of non-neighbour links deeper than the margin. The summary's collision
figures agree with the recording."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from shared.algorithms.mapping.collisions import CollisionStep
from shared.models.hands import load_hand
from shared.wire.messages import HandState, JointCommand, MappingInfo
from shared.wire.recording.reader import decode_recorded, iter_recorded
from tests.test_collisions import checked_distances

pytestmark = pytest.mark.graph

HAND = "dlr_hit2"
MARGIN = 0.001  # [m] the mapping's default collision_margin
RELEASE_FRAMES = 10  # commands after a finger's k was last > 0 in which its pinch's pair may still be parting


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> dict:
    out = tmp_path_factory.mktemp("collisions") / "session"
    argv = ["run", "--hand", HAND, "--scenario", "random", "--seconds", "3", "--out", str(out), "--json"]
    proc = subprocess.run(
        [sys.executable, "-m", "shared.apps.cli.main", *argv], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    messages: dict[type, list] = {JointCommand: [], MappingInfo: [], HandState: []}
    for record in iter_recorded(out / "session.mcap"):
        if record.topic.startswith(f"handmap/run/th/{HAND}/") and record.topic.rsplit("/", 1)[1] in (
            "command",
            "mapping",
            "state",
        ):
            message = decode_recorded(record)
            messages[type(message)].append(message)
    return {"summary": json.loads(proc.stdout), "messages": messages}


def test_no_recorded_command_puts_a_pair_deeper_than_the_margin(session: dict) -> None:
    """Every pair that is never a pinch's: no command puts it deeper than the margin. A pinch's pair (the thumb's
    and a finger's distal links, free while the finger's k > 0, their capsules then overlapping by design) is
    checked again once k is 0: deeper than the margin only in the few commands after a release, while the step
    parts them within its velocity box (the known limit: 3 of 683 commands in the run measured, up to 8.2 mm)."""
    hand = load_hand(HAND)
    step = CollisionStep(hand, MARGIN)
    arrays = step.model.arrays
    commands, infos = session["messages"][JointCommand], session["messages"][MappingInfo]
    gains = {(i.lineage.source_seq, i.lineage.source_stamp_ns): [f.k for f in i.fingers] for i in infos}
    fresh = [c for c in commands if not c.stale]  # a held command repeats one of these
    assert fresh, "no command recorded"
    deepest, released, recent = 0.0, [], []
    for command in fresh:
        k = gains.get((command.lineage.source_seq, command.lineage.source_stamp_ns))
        # a command whose info is not in the recording: every pinch pair checked too (stricter)
        k = np.zeros(len(hand.fingers)) if k is None else np.array(k)
        recent = [*recent[-RELEASE_FRAMES:], k]
        d = checked_distances(step, np.array(command.positions), k)
        checked = arrays.pair_pinch[[f < 0 or k[f] <= 0 for f in arrays.pair_pinch]]
        never_pinch = checked < 0
        if never_pinch.any():
            deepest = max(deepest, -float(d[never_pinch].min()))
        for f in set(checked[(~never_pinch) & (d < -MARGIN)].tolist()):
            released.append((any(before[f] > 0 for before in recent[:-1]), hand.fingers[f], float(d.min())))
    assert deepest <= MARGIN, f"a command puts two links {deepest * 1e3:.2f} mm into each other"
    assert all(r[0] for r in released), f"a pinch's pair deeper than the margin away from a release: {released}"


def test_the_summary_has_the_collision_figures_of_the_recording(session: dict) -> None:
    figures = session["summary"]["collisions"][HAND]
    infos = session["messages"][MappingInfo]
    mapper = figures["mapper"]
    assert mapper["commands"] == len(infos) and all(i.collision_step for i in infos)
    changed = sum(i.collision_changed for i in infos)
    assert mapper["changed_percent"] == pytest.approx(100.0 * changed / len(infos))
    assert mapper["largest_change_rad"] == pytest.approx(max((i.collision_change_rad for i in infos), default=0.0))
    closest = [i.collision_closest_m for i in infos if i.HasField("collision_closest_m")]
    assert mapper["closest_mm"] == (pytest.approx(min(closest) * 1e3) if closest else None)
    states = session["messages"][HandState]  # the recorder's: from the scenario's start, the logger's from earlier
    sim = figures["sim"]
    assert sim["states"] >= len(states)
    deepest = max((c.depth_m for s in states for c in s.self_contacts), default=0.0)
    assert sim["deepest_mm"] >= deepest * 1e3 - 1e-9
