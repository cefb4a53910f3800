"""The mapping's quality is scored on sampled frames (`score_period_ns`): one frame per period of PH stamps, whatever
order its mapping info and command arrive in (the observers hand on each stream's batch whole, so a period's
infos all come before its commands); without a period, every mapped frame."""

from __future__ import annotations

from pathlib import Path

import pytest

from shared.nodes.figures.session import SessionMetrics
from shared.wire.messages import JointCommand, MappingInfo, decode
from shared.wire.recording.reader import TYPES, iter_recorded
from shared.wire.transport.keys import Keys

EXAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "example" / "session.mcap"
PERIOD_NS = 20_000_000  # 50 Hz, as the metrics logger


def mapped_messages() -> tuple[Keys, list[tuple[str, object]]]:
    records = [r for r in iter_recorded(EXAMPLE) if r.topic.endswith(("/mapping", "/command"))]
    keys = Keys(records[0].topic.split("/")[1])
    return keys, [(r.topic, decode(r.data, TYPES[r.schema])) for r in records]


def in_batches(messages: list, size: int) -> list:
    """Each stream's messages in runs of `size`, the streams taking turns (as the observers hand them on)."""
    streams: dict[str, list] = {}
    for key, m in messages:
        streams.setdefault(key, []).append((key, m))
    out = []
    for start in range(0, max(len(v) for v in streams.values()), size):
        for runs in streams.values():
            out += runs[start : start + size]
    return out


@pytest.mark.parametrize("period_ns", [PERIOD_NS, 0])
def test_one_frame_is_scored_per_period_of_ph_stamps(period_ns: int) -> None:
    keys, messages = mapped_messages()
    frames = {m.lineage.source_stamp_ns for _, m in messages if isinstance(m, MappingInfo)}
    commands = {m.lineage.source_stamp_ns for _, m in messages if isinstance(m, JointCommand) and not m.stale}
    mapped = frames & commands
    assert len(mapped) > 300
    metrics = SessionMetrics(keys, score_period_ns=period_ns)
    scored: list[int] = []
    score = metrics._score

    def counted(hand: str, info: MappingInfo, command: JointCommand) -> None:
        scored.append(info.lineage.source_stamp_ns)
        score(hand, info, command)

    metrics._score = counted
    for key, m in in_batches(messages, size=8):
        metrics.add(key, m, m.header.stamp_ns)
    if period_ns:
        periods = {t // period_ns for t in mapped}
        assert sorted(t // period_ns for t in scored) == sorted(periods)  # each period once
    else:
        assert sorted(scored) == sorted(mapped)
    assert metrics.quality and metrics.summary()["mapping"]
