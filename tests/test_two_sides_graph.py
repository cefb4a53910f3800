"""Both sides through the real graph: `handmap run` with a right and a left robot hand, the glove emulator playing
each side its own scenario; the MCAP read back holds both PH streams, each hand's commands made from its own
side's frames, no frame lost on the reliable streams, and `replay --verify` re-maps both hands."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from shared.models.hands.propose import propose, write_folder
from shared.wire.messages import HandJoints, JointCommand, MappingInfo
from shared.wire.recording.reader import iter_recorded
from tests.support import handmap

pytestmark = pytest.mark.graph

SHADOW_LEFT = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_left.urdf"


def test_both_sides_from_the_emulator_each_hand_from_its_side(tmp_path: Path) -> None:
    left = write_folder(propose(SHADOW_LEFT), tmp_path / "shadow_left")
    out = tmp_path / "session"
    args = ["run", "--hand", "right=allegro", "--hand", f"left={left}", "--mode", "distance", "--rate", "200"]
    args += ["--scenario", "right=tip_to_tip", "--scenario", "left=open_close", "--seconds", "2"]
    proc = handmap(*args, "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    summary = json.loads(proc.stdout)

    frames: dict[str, list[HandJoints]] = {"ph/joints": [], "ph/left/joints": []}
    commands: dict[str, list[JointCommand]] = {"allegro": [], "shadow_left": []}
    primaries: dict[str, set[str]] = {"allegro": set(), "shadow_left": set()}
    for record in iter_recorded(out / "session.mcap"):
        stream = record.topic.split("/", 2)[2]
        if stream in frames:
            frames[stream].append(HandJoints.FromString(record.data))
        elif stream.endswith("/command"):
            command = JointCommand.FromString(record.data)
            commands[command.hand].append(command)
        elif stream.endswith("/mapping"):
            info = MappingInfo.FromString(record.data)
            primaries[info.hand].add(info.primary_hand)

    # Both PH streams, every frame of each (2 s at 200 Hz), each frame naming its side, hand and scenario.
    right, left_frames = frames["ph/joints"], frames["ph/left/joints"]
    assert len(right) == len(left_frames) == 400
    assert {(f.side, f.hand, f.scenario) for f in right} == {("right", "paradigmatic", "tip_to_tip")}
    assert {(f.side, f.hand, f.scenario) for f in left_frames} == {("left", "paradigmatic_left", "open_close")}
    # Each hand's commands come from its own side's frames (their lineage names the frame), never the other's.
    mine = {"allegro": right, "shadow_left": left_frames}
    for hand, own in mine.items():
        made_from = {(c.lineage.source_seq, c.lineage.source_stamp_ns) for c in commands[hand] if not c.stale}
        own_frames = {(f.header.seq, f.header.stamp_ns) for f in own}
        assert made_from and made_from <= own_frames, hand  # (how many: as many as the load let it map)
    assert primaries == {"allegro": {"paradigmatic"}, "shadow_left": {"paradigmatic_left"}}

    # Zero loss on the reliable streams: what the source published is what was recorded, no sequence gap.
    assert summary["published"]["ph/joints"] == summary["recorded"]["ph/joints"] == 400
    assert summary["published"]["ph/left/joints"] == summary["recorded"]["ph/left/joints"] == 400
    assert not summary["drops_by_stream"]
    sides = summary["sides"]
    assert sides["right"]["hands"] == ["allegro"] and sides["left"]["hands"] == ["shadow_left"]
    assert sides["left"]["frames"] == 400 and "end_to_end" in sides["left"]["latency_us"]

    verified = handmap("replay", str(out / "session.mcap"), "--verify", "--json")
    assert verified.returncode == 0, verified.stdout[-2000:] + verified.stderr[-2000:]
    result = json.loads(verified.stdout)
    assert result["mismatches"] == 0
    assert {h: v["side"] for h, v in result["hands"].items()} == {"allegro": "right", "shadow_left": "left"}
    assert all(v["frames"] > 0 for v in result["hands"].values())


def test_both_of_a_persons_hands_from_one_keypoint_file(tmp_path: Path) -> None:
    """A keypoint file with both hands drives both PHs: the real right hand of tests/data/human (MediaPipe) and,
    as the data has no left hand, its mirror image as the left. Each side is fitted, each hand maps its own side,
    and the summary's input block judges each hand's pinch against its own side."""
    import numpy as np

    from shared.models.human.palm import mirror

    real = np.load(Path(__file__).parent / "data" / "human" / "keypoints_mediapipe.npz")
    right, seen = real["world_landmarks_m"][:60], real["detected"][:60]
    both = tmp_path / "both.npz"
    np.savez(
        both,
        keypoints=np.stack([mirror(right), right], axis=1),
        sides=["left", "right"],
        fps=30.0,
        detected=np.stack([seen, seen], axis=1),
    )
    left = write_folder(propose(SHADOW_LEFT), tmp_path / "shadow_left")
    out = tmp_path / "session"
    proc = handmap(
        "run",
        "--hand",
        "allegro",
        "--hand",
        str(left),
        "--input",
        str(both),
        "--mode",
        "distance",
        "--out",
        str(out),
        "--json",
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    summary = json.loads(proc.stdout)
    assert summary["published"]["ph/joints"] == summary["published"]["ph/left/joints"] == int(seen.sum())
    block = summary["input"]
    assert {s: v["fitted"] for s, v in block["sides"].items()} == {"left": int(seen.sum()), "right": int(seen.sum())}
    assert block["sides"]["left"]["hands"] == ["shadow_left"] and block["sides"]["right"]["hands"] == ["allegro"]
    # The mirrored left hand fits as the right one does: the same thumb–finger distances.
    for finger, figures in block["sides"]["left"]["pinch"].items():
        assert figures["human_min_mm"] == pytest.approx(block["sides"]["right"]["pinch"][finger]["human_min_mm"])
    assert set(block["pinch"]) == {"allegro", "shadow_left"}
    primaries: dict[str, set[str]] = {"allegro": set(), "shadow_left": set()}
    for record in iter_recorded(out / "session.mcap"):
        if record.topic.endswith("/mapping"):
            info = MappingInfo.FromString(record.data)
            primaries[info.hand].add(info.primary_hand)
    assert primaries == {"allegro": {"paradigmatic"}, "shadow_left": {"paradigmatic_left"}}
