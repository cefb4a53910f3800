"""Keypoint input through the real graph: `handmap run --input` on the real keypoints and on the real video
makes a complete session (both PH streams recorded, the summary's input block, replay --verify clean), and an
external process's HandKeypoints drive a running graph. Synchronised on messages and liveliness only; the
inputs are cut from tests/data/human so that a run takes seconds."""

from __future__ import annotations

import json
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from shared.wire.messages import HandJoints, HandKeypoints, JointCommand, KeypointFit
from shared.wire.recording.reader import iter_recorded
from tests.support import handmap

pytestmark = pytest.mark.graph

HUMAN = Path(__file__).resolve().parent / "data" / "human"
FRAMES = 150  # 5 s at 30 Hz: the clip's first thumb-index approach
INPUT_KEYS = {"kind", "frames", "rate_hz", "rejected", "fit_us", "residual_mm", "pinch"}
PINCH_KEYS = {"human_min_mm", "th_command_min_mm", "th_sim_min_mm"}


def _recorded(mcap: Path) -> dict[str, list]:
    kinds = {"ph/joints": HandJoints, "ph/keypoints": HandKeypoints, "ph/fit": KeypointFit}
    out: dict[str, list] = {name: [] for name in kinds}
    out["command"] = []
    for record in iter_recorded(mcap):
        stream = record.topic.split("/", 2)[2]
        if stream in kinds:
            out[stream].append(kinds[stream].FromString(record.data))
        elif stream.endswith("/command"):
            out["command"].append(JointCommand.FromString(record.data))
    return out


def _check_session(out: Path, summary: dict, kind: str, frames: int) -> None:
    block = summary["input"]
    assert set(block) >= INPUT_KEYS and block["kind"] == kind, block
    assert block["frames"] == frames and block["fitted"] + block["no_hand"] + sum(block["rejected"].values()) == frames
    assert block["rate_hz"] > 0 and block["fit_us"]["median"] > 0 and block["residual_mm"]["median"] > 0
    assert set(block["pinch"]) == {"allegro"} and set(block["pinch"]["allegro"]) == {"index", "middle", "ring"}
    for finger in block["pinch"]["allegro"].values():
        assert set(finger) >= PINCH_KEYS and all(finger[k] is not None and finger[k] >= 0 for k in PINCH_KEYS)
    rec = _recorded(out / "session.mcap")
    assert len(rec["ph/keypoints"]) == frames and len(rec["ph/joints"]) == block["fitted"] == len(rec["ph/fit"])
    # Every PH frame names the keypoints frame it was fitted from; the commands descend from those keypoints.
    captured = {(k.header.seq, k.capture_stamp_ns) for k in rec["ph/keypoints"]}
    lineage = {(j.lineage.source_seq, j.lineage.source_stamp_ns) for j in rec["ph/joints"]}
    assert lineage <= captured
    fresh = [c for c in rec["command"] if not c.stale]
    assert fresh and {(c.lineage.source_seq, c.lineage.source_stamp_ns) for c in fresh} <= lineage
    verify = handmap("replay", str(out / "session.mcap"), "--verify", "--json")
    assert verify.returncode == 0, verify.stderr[-2000:]
    result = json.loads(verify.stdout)
    assert result["frames"] > 0 and result["mismatches"] == 0, result


def _run(out: Path, *args: str) -> dict:
    proc = handmap("run", *args, "--out", str(out), "--json", timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return json.loads(proc.stdout)


def test_run_on_real_keypoints_makes_a_complete_session(tmp_path: Path) -> None:
    with np.load(HUMAN / "keypoints_mediapipe.npz") as z:
        points = z["world_landmarks_m"][:FRAMES]
    clip = tmp_path / "clip.npz"
    np.savez(clip, world_landmarks_m=points, fps=30.0)
    summary = _run(tmp_path / "session", "--input", str(clip))
    _check_session(tmp_path / "session", summary, "file", FRAMES)
    assert summary["rates_hz"]["ph/joints"]["requested"] == 30.0


def test_run_on_the_real_video_makes_a_complete_session(tmp_path: Path) -> None:
    pytest.importorskip("mediapipe", reason="video input needs the video extra")
    import cv2

    source = cv2.VideoCapture(str(HUMAN / "human_hand_video.mp4"))
    fps = source.get(cv2.CAP_PROP_FPS)
    ok, frame = source.read()
    clip = tmp_path / "clip.mp4"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"mp4v"), fps, (frame.shape[1], frame.shape[0]))
    n = 0
    while ok and n < FRAMES:
        writer.write(frame)
        n += 1
        ok, frame = source.read()
    writer.release()
    source.release()
    summary = _run(tmp_path / "session", "--input", str(clip), "--hand-model", str(HUMAN / "hand_landmarker.task"))
    _check_session(tmp_path / "session", summary, "video", FRAMES)


def test_an_external_clients_keypoints_drive_a_running_graph(tmp_path: Path) -> None:
    from shared.apps.launch.graph import Graph
    from shared.nodes.keypoints import keypoints_message
    from shared.wire.transport.channels import Outlet
    from tests.support import Inbox, Lines, graph_settings

    with np.load(HUMAN / "keypoints_mediapipe.npz") as z:
        points = z["world_landmarks_m"][:30]
    lines = Lines()
    settings = graph_settings("kpclient", HANDMAP_INPUT="zenoh", HANDMAP_OUT_DIR=str(tmp_path))
    services = ["router", "source", "mapper-allegro", "sim-allegro"]
    with Graph(services=services, settings=settings, output=lines) as g:
        commands, fits = Inbox(JointCommand), Inbox(KeypointFit)
        subs = [
            g.session.declare_subscriber(g.keys.command("allegro"), commands),
            g.session.declare_subscriber(g.keys.ph_fit, fits),
        ]
        client = Outlet(g.session, g.keys.ph_keypoints, "client", latest_value=False)
        sent = []
        for p in points:  # a tracker: each frame once the previous one's fit is back (the clock only stamps)
            msg = keypoints_message(p, "right", time.time_ns())
            client.put(msg)
            sent.append(msg.capture_stamp_ns)
            assert fits.wait_for(lambda f, s=sent[-1]: f.lineage.source_stamp_ns == s) is not None, lines.tail(30)
        bad = keypoints_message(points[0] * 10.0, "right", time.time_ns())  # implausible bones: never forwarded
        client.put(bad)
        last = keypoints_message(points[-1], "right", time.time_ns())
        client.put(last)
        command = commands.wait_for(lambda c: c.lineage.source_stamp_ns == last.capture_stamp_ns and not c.stale)
        assert command is not None, lines.tail(30)
        mapped = {c.lineage.source_stamp_ns for c in commands.snapshot()}
        assert bad.capture_stamp_ns not in mapped and mapped <= {*sent, last.capture_stamp_ns}
        assert all(f.input == "zenoh" for f in fits.snapshot())
        for sub in subs:
            sub.undeclare()
    assert Counter(g.exit_codes.values()) == Counter({0: len(services)}), (g.exit_codes, lines.tail(30))
    assert any("rejected keypoints (bone_length" in line for line in lines), lines.tail(30)
