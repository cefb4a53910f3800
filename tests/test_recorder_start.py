"""Where a recording starts, in process: the paused lead-in (a simulator's idle states, start-up status) is skipped,
and the session's first control message, primary-hand frame or mapper output starts it, whichever the recorder
sees first. (The observers take the publishers' batches before the messages sent one by one, and a mapper's first
batch can come before the source's: its first mapping infos were once lost, `test_run`'s gap at seq 1-4.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from shared.nodes.recorder import RecorderNode
from shared.wire.messages import Control, HandState, MappingInfo, Stamper
from shared.wire.recording.reader import iter_recorded
from shared.wire.transport.keys import Keys

T0 = 1_800_000_000_000_000_000  # [ns]


def message(kind, publisher: str, seq_t: int, **fields):
    m = kind(**fields)
    Stamper(publisher).stamp(m, T0 + seq_t)
    return m.SerializeToString()


@pytest.mark.parametrize("first", ["mapping", "control"])
def test_the_first_mapper_output_or_control_starts_the_recording(tmp_path: Path, first: str) -> None:
    keys = Keys("start")
    node = RecorderNode(keys, tmp_path, 0.05, {})
    node.on_message(keys.state("allegro"), message(HandState, "sim-allegro", 0, hand="allegro"), T0)  # idle
    infos = [message(MappingInfo, "mapper-allegro", i, hand="allegro") for i in range(4)]
    start = message(Control, "run", 0, action=Control.START)
    if first == "mapping":
        for info in infos:
            node.on_message(keys.mapping("allegro"), info, T0)
        node.on_message(keys.control, start, T0)
    else:
        node.on_message(keys.control, start, T0)
        for info in infos:
            node.on_message(keys.mapping("allegro"), info, T0)
    node.on_message(keys.state("allegro"), message(HandState, "sim-allegro", 1, hand="allegro"), T0)
    node.close()
    topics = [r.topic for r in iter_recorded(tmp_path / "session.mcap")]
    assert node.lead_in_skipped == 1
    assert topics.count(keys.mapping("allegro")) == 4 and keys.control in topics
    assert topics.count(keys.state("allegro")) == 1  # the one after the start
