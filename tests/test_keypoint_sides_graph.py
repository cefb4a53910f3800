"""A two-hand keypoint file through real processes: the source (`--input both.npz`, `HANDMAP_SIDES=left,right`)
and the recorder on a real Zenoh router, the MCAP read back. Each side's keypoints, PH frames and fits are
recorded on that side's keys, every PH frame names the keypoints frame it came from, no frame is lost, and the
left hand's frames out of view are its no-hand frames while the right goes on. (At the source's outputs: the
mappers' side routing is another branch's.)

Real data: the right hand is tests/data/human's real one, as recorded; the left is that right hand mirrored
(x negated) and reversed in time.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from shared.models.human.palm import mirror
from shared.wire.messages import Control, HandJoints, HandKeypoints, KeypointFit, ServiceStatus
from shared.wire.recording.reader import iter_recorded
from tests.support import Inbox, Lines, graph_settings

pytestmark = pytest.mark.graph

DATA = Path(__file__).resolve().parent / "data" / "human" / "keypoints_mediapipe.npz"
FRAMES = 90  # 3 s at 30 Hz
GONE = range(30, 45)  # the left hand's frames out of view
KINDS = {"keypoints": HandKeypoints, "joints": HandJoints, "fit": KeypointFit}


def _recorded(mcap: Path) -> dict[tuple[str, str], list]:
    from shared.wire.transport.keys import ph_key_side

    out: dict[tuple[str, str], list] = {(side, kind): [] for side in ("left", "right") for kind in KINDS}
    for record in iter_recorded(mcap):
        side_kind = ph_key_side(record.topic)
        if side_kind is not None and side_kind[1] in KINDS:
            out[side_kind].append(KINDS[side_kind[1]].FromString(record.data))
    return out


def test_a_two_hand_file_drives_both_phs_and_is_recorded_per_side(tmp_path: Path) -> None:
    from shared.apps.launch.graph import Graph
    from shared.wire.transport.channels import Outlet

    with np.load(DATA) as z:
        right = z["world_landmarks_m"][:FRAMES]
    detected = np.ones((FRAMES, 2), dtype=bool)
    detected[GONE, 0] = False
    both = tmp_path / "both.npz"
    hands = np.stack([mirror(right[::-1]), right], axis=1)
    np.savez(both, keypoints=hands, sides=["left", "right"], fps=30.0, detected=detected)
    out = tmp_path / "session"
    out.mkdir()
    lines = Lines()
    settings = graph_settings(
        "kptwo", HANDMAP_INPUT=str(both), HANDMAP_SIDES="left,right", HANDMAP_PAUSED="1", HANDMAP_OUT_DIR=str(out)
    )
    services = ["router", "source", "recorder"]
    with Graph(services=services, settings=settings, output=lines) as g:
        status = Inbox(ServiceStatus)
        sub = g.session.declare_subscriber(g.keys.status("source"), status)
        Outlet(g.session, g.keys.control, "test", latest_value=False).put(Control(action=Control.START))
        done = status.wait_for(lambda s: s.counters.get("input_done", 0) == 1)
        assert done is not None, lines.tail(30)
        sub.undeclare()
    assert Counter(g.exit_codes.values()) == Counter({0: len(services)}), (g.exit_codes, lines.tail(30))
    c = done.counters
    assert (c["keypoint_frames_left"], c["no_hand_frames_left"], c["fitted_frames_left"]) == (
        FRAMES,
        len(GONE),
        FRAMES - len(GONE),
    )
    assert (c["keypoint_frames_right"], c["no_hand_frames_right"], c["fitted_frames_right"]) == (FRAMES, 0, FRAMES)
    assert not done.rejected, done.rejected
    rec = _recorded(out / "session.mcap")
    for side, fitted in (("left", FRAMES - len(GONE)), ("right", FRAMES)):
        keypoints, joints, fits = (rec[side, kind] for kind in KINDS)
        assert len(keypoints) == FRAMES and len(joints) == len(fits) == fitted, (side, len(keypoints), len(joints))
        # Reliable streams, nothing lost: each publisher's seq runs 1, 2, ... without a gap.
        for stream in (keypoints, joints, fits):
            assert [m.header.seq for m in stream] == list(range(1, len(stream) + 1))
        assert {k.side for k in keypoints} == {side} and {(j.side, f.side) for j, f in zip(joints, fits)} == {
            (side, side)
        }
        assert {j.hand for j in joints} == {"paradigmatic" if side == "right" else "paradigmatic_left"}
        captured = {(k.header.seq, k.capture_stamp_ns) for k in keypoints if not k.no_hand}
        assert {(j.lineage.source_seq, j.lineage.source_stamp_ns) for j in joints} == captured
    no_hand = [i for i, k in enumerate(rec["left", "keypoints"]) if k.no_hand]
    assert no_hand == list(GONE) and not any(k.no_hand for k in rec["right", "keypoints"])
    # The right hand is the recorded one, unmirrored: its keypoints went out as they are in the file.
    sent = np.array([k.positions_m for k in rec["right", "keypoints"]]).reshape(FRAMES, 21, 3)
    assert np.allclose(sent, right)
