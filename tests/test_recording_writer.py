"""The recorder's MCAP writing: its fast message path writes the very bytes mcap's own `add_message` writes."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from mcap.reader import make_reader

from shared.wire.recording.reader import TYPES, iter_recorded
from shared.wire.recording.writer import MessageAppender, SessionWriter

EXAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "example" / "session.mcap"


def write(path: Path, records: list, chunk_size: int, fast: bool) -> bytes:
    writer = SessionWriter(path, flush_interval_s=math.inf, chunk_size=chunk_size)
    if not fast:
        writer._append = writer._writer.add_message  # mcap's own path
    else:
        assert MessageAppender(writer._writer, chunk_size).available, "mcap's Writer no longer looks as expected"
    writer.metadata("session", {"session": "test"})
    for r in records:
        writer.write(r.topic, TYPES[r.schema], r.data, r.log_time_ns, r.publish_time_ns, r.sequence)
    writer.close()
    return path.read_bytes()


@pytest.mark.parametrize("chunk_size", [256 * 1024, 2000])  # chunks closed at the end / by size, mid-stream
def test_the_fast_path_writes_what_mcap_writes(tmp_path: Path, chunk_size: int) -> None:
    records = list(iter_recorded(EXAMPLE))
    assert len(records) > 1000 and len({r.topic for r in records}) > 4
    mcap_bytes = write(tmp_path / "mcap.mcap", records, chunk_size, fast=False)
    fast_bytes = write(tmp_path / "fast.mcap", records, chunk_size, fast=True)
    assert fast_bytes == mcap_bytes
    with open(tmp_path / "fast.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(records)
        assert len(summary.chunk_indexes) > (10 if chunk_size < 10_000 else 0)
        back = [(m.channel_id, m.log_time, m.data) for _, _, m in reader.iter_messages(log_time_order=False)]
    assert [data for _, _, data in back] == [r.data for r in records]
