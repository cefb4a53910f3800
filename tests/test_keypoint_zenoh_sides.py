"""HandKeypoints from an outside tracker for both hands, through a real Zenoh router to the source service run as
a process (`--input zenoh`, `HANDMAP_SIDES=left,right`): each side's frames on its own key are fitted to the PH
of that side and come back on ph/joints and ph/left/joints; a frame on the left PH's key that says it is a right
hand is rejected, counted and never fitted. Synchronised on messages and liveliness only.

Real data: the right hand is the real one of tests/data/human as recorded; the left hand is that right hand
mirrored (x negated), reversed in time so that the two hands differ.
"""

from __future__ import annotations

import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from shared.models.human.palm import mirror
from shared.nodes.keypoints import keypoints_message
from shared.wire.messages import HandJoints, KeypointFit, ServiceStatus
from tests.support import Inbox, Lines, graph_settings

pytestmark = pytest.mark.graph

DATA = Path(__file__).resolve().parent / "data" / "human" / "keypoints_mediapipe.npz"
FRAMES = 20


def test_an_outside_trackers_two_hands_are_routed_by_side(tmp_path: Path) -> None:
    from shared.apps.launch.graph import Graph
    from shared.wire.transport.channels import Outlet

    with np.load(DATA) as z:
        right = z["world_landmarks_m"][:FRAMES]
    left = mirror(right[::-1])
    lines = Lines()
    settings = graph_settings(
        "kpsides", HANDMAP_INPUT="zenoh", HANDMAP_SIDES="left,right", HANDMAP_OUT_DIR=str(tmp_path)
    )
    services = ["router", "source"]
    with Graph(services=services, settings=settings, output=lines) as g:
        k = g.keys
        inbox = {
            "right": Inbox(HandJoints),
            "left": Inbox(HandJoints),
            "right fit": Inbox(KeypointFit),
            "left fit": Inbox(KeypointFit),
            "status": Inbox(ServiceStatus),
        }
        keys = {
            "right": k.key("ph/joints"),
            "left": k.key("ph/left/joints"),
            "right fit": k.key("ph/fit"),
            "left fit": k.key("ph/left/fit"),
            "status": k.status("source"),
        }
        subs = [g.session.declare_subscriber(keys[name], inbox[name]) for name in inbox]
        tracker = {
            "right": Outlet(g.session, k.key("ph/keypoints"), "tracker", latest_value=False),
            "left": Outlet(g.session, k.key("ph/left/keypoints"), "tracker", latest_value=False),
        }
        sent: dict[str, list[int]] = {"right": [], "left": []}
        for i in range(FRAMES):  # each frame once the previous one's fit is back (the clock only stamps)
            for side, points in (("right", right[i]), ("left", left[i])):
                msg = keypoints_message(points, side, time.time_ns())
                tracker[side].put(msg)
                sent[side].append(msg.capture_stamp_ns)
                fit = inbox[f"{side} fit"].wait_for(lambda f, s=msg.capture_stamp_ns: f.lineage.source_stamp_ns == s)
                assert fit is not None and fit.side == side, lines.tail(30)
        # The right hand on the left PH's key: rejected there, never fitted; the next good frame still is.
        wrong = keypoints_message(right[0], "right", time.time_ns())
        tracker["left"].put(wrong)
        good = keypoints_message(left[0], "left", time.time_ns())
        tracker["left"].put(good)
        assert inbox["left"].wait_for(lambda j: j.lineage.source_stamp_ns == good.capture_stamp_ns), lines.tail(30)
        status = inbox["status"].wait_for(lambda s: s.rejected.get("wrong_side", 0) >= 1)
        assert status is not None and status.rejected["wrong_side"] == 1, lines.tail(30)
        counted = inbox["status"].wait_for(lambda s: s.counters.get("fitted_frames_left", 0) == FRAMES + 1)
        assert counted is not None, lines.tail(30)
        assert counted.counters["keypoint_frames_left"] == FRAMES + 2  # the rejected one came too
        assert counted.counters["fitted_frames_right"] == counted.counters["keypoint_frames_right"] == FRAMES
        for sub in subs:
            sub.undeclare()
    joints = {side: inbox[side].snapshot() for side in ("right", "left")}
    assert {(j.hand, j.side) for j in joints["right"]} == {("paradigmatic", "right")}
    assert {(j.hand, j.side) for j in joints["left"]} == {("paradigmatic_left", "left")}
    assert [j.lineage.source_stamp_ns for j in joints["right"]] == sent["right"]
    assert [j.lineage.source_stamp_ns for j in joints["left"]] == [*sent["left"], good.capture_stamp_ns]
    assert Counter(g.exit_codes.values()) == Counter({0: len(services)}), (g.exit_codes, lines.tail(30))
    assert any(
        "rejected left keypoints (wrong_side #1): wrong_side: keypoints of the right hand on ph/left/keypoints" in line
        for line in lines
    ), lines.tail(30)


def test_a_one_hand_session_keeps_a_left_hand_mirrored_into_the_right_ph(tmp_path: Path) -> None:
    """`--input-side left` with the right PH alone (the default `--sides`): a left hand (the real right one
    mirrored) on ph/keypoints drives the right PH, as before there were two sides; frames on the left PH's key,
    which this source does not drive, are counted and not fitted."""
    from shared.apps.launch.graph import Graph
    from shared.wire.transport.channels import Outlet

    with np.load(DATA) as z:
        left = mirror(z["world_landmarks_m"][:5])
    lines = Lines()
    settings = graph_settings(
        "kpmirror", HANDMAP_INPUT="zenoh", HANDMAP_INPUT_SIDE="left", HANDMAP_OUT_DIR=str(tmp_path)
    )
    with Graph(services=["router", "source"], settings=settings, output=lines) as g:
        joints, status = Inbox(HandJoints), Inbox(ServiceStatus)
        subs = [
            g.session.declare_subscriber(g.keys.ph_joints, joints),
            g.session.declare_subscriber(g.keys.status("source"), status),
        ]
        right_key = Outlet(g.session, g.keys.ph_keypoints, "tracker", latest_value=False)
        left_key = Outlet(g.session, g.keys.key("ph/left/keypoints"), "tracker", latest_value=False)
        undriven = keypoints_message(left[0], "left", time.time_ns())
        left_key.put(undriven)
        for points in left:
            msg = keypoints_message(points, "left", time.time_ns())
            right_key.put(msg)
            assert joints.wait_for(lambda j, s=msg.capture_stamp_ns: j.lineage.source_stamp_ns == s), lines.tail(30)
        counted = status.wait_for(lambda s: s.counters.get("undriven_keypoint_frames", 0) == 1)
        assert counted is not None and counted.counters["keypoint_frames"] == len(left), lines.tail(30)
        for sub in subs:
            sub.undeclare()
    assert {(j.hand, j.side) for j in joints.snapshot()} == {("paradigmatic", "right")}
    assert undriven.capture_stamp_ns not in {j.lineage.source_stamp_ns for j in joints.snapshot()}
    assert any("HandKeypoints on ph/left/keypoints: this source drives the right PH" in line for line in lines)
