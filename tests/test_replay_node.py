"""A recording's PH frames played again (`ReplayNode`, what `source --replay` runs), on a fake clock: each frame
due at its recorded time from the first over the speed, as a fresh frame of its own; looping starts over."""

from __future__ import annotations

import pytest

from shared.core.errors import ParameterError
from shared.nodes.replay import ReplayNode
from shared.wire.messages import HandJoints

MS = 1_000_000  # [ns]


def frames(n: int, period_ns: int = 10 * MS) -> list[HandJoints]:
    out = []
    for i in range(n):
        frame = HandJoints(hand="paradigmatic", positions=[float(i)])
        frame.header.seq, frame.header.stamp_ns = i + 1, 5_000 * MS + i * period_ns
        frame.lineage.source_seq = 99  # a fitted frame's lineage: a replay is its own source
        out.append(frame)
    return out


def played(node: ReplayNode, now_ns: int) -> list[float]:
    return [out.message.positions[0] for out in node.step((), now_ns)]


def test_frames_come_at_their_recorded_times_over_the_speed() -> None:
    node = ReplayNode(frames(5), speed=2.0)
    assert node.next_due_ns() == 0
    t0 = 1_000 * MS
    assert played(node, t0) == [0.0]  # the first step starts the replay's clock
    assert node.next_due_ns() == t0 + 5 * MS  # 10 ms apart recorded, 5 ms at twice the speed
    assert played(node, t0 + 4 * MS) == []
    assert played(node, t0 + 11 * MS) == [1.0, 2.0]  # a late step catches up, in order
    assert played(node, t0 + 100 * MS) == [3.0, 4.0]
    assert node.next_due_ns() is None and node.published == 5


def test_a_replayed_frame_is_its_own_source() -> None:
    node = ReplayNode(frames(1))
    (out,) = node.step((), 0)
    assert out.stream == "ph/joints" and not out.message.HasField("lineage")


def test_looping_starts_over_and_bad_settings_are_refused() -> None:
    node = ReplayNode(frames(2), loop=True)
    assert played(node, 0) == [0.0]
    assert played(node, 10 * MS) == [1.0, 0.0]  # the last frame, and over again from there
    assert node.next_due_ns() == 20 * MS
    assert played(node, 20 * MS) == [1.0, 0.0]
    with pytest.raises(ParameterError, match="--speed 0"):
        ReplayNode(frames(2), speed=0)
    with pytest.raises(ParameterError, match="no primary-hand frames"):
        ReplayNode([])
