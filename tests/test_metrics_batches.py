"""The metrics logger takes a publisher's batch at once (`on_batch`): the same figures as message by message, and a
bad message inside a batch is rejected alone, the rest of the batch taken."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from shared.nodes.metrics import MetricsNode
from shared.wire.messages import JointCommand, MappingInfo
from shared.wire.recording.reader import iter_recorded
from shared.wire.transport.keys import Keys

EXAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "example" / "session.mcap"
BATCHED = ("/ph/joints", "/command", "/mapping")


def recorded() -> tuple[Keys, list]:
    records = list(iter_recorded(EXAMPLE))
    return Keys(records[0].topic.split("/")[1]), records


def runs(records: list, size: int) -> list[tuple[str, list[bytes], int]]:
    """Each batched stream's messages in runs of at most `size`, in their order (the observers' batches); the others
    one by one, after the runs waiting (the observers take the batches first: a state's tip gaps need its frames)."""
    out: list[tuple[str, list[bytes], int]] = []
    waiting: dict[str, list[bytes]] = {}
    for r in records:
        if not r.topic.endswith(BATCHED):
            out += [(topic, run, r.log_time_ns) for topic, run in waiting.items()]
            waiting.clear()
            out.append((r.topic, [r.data], r.log_time_ns))
            continue
        run = waiting.setdefault(r.topic, [])
        run.append(r.data)
        if len(run) == size:
            out.append((r.topic, waiting.pop(r.topic), r.log_time_ns))
    out += [(topic, run, 0) for topic, run in waiting.items()]
    return out


def node(keys: Keys) -> MetricsNode:
    return MetricsNode(keys, {"ph/joints": 200.0}, "paradigmatic", hands=["allegro"], score_rate_hz=None)


def close(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(close(a[k], b[k]) for k in a)
    if isinstance(a, float):
        return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-12)
    return a == b


def test_batches_give_the_figures_messages_give() -> None:
    keys, records = recorded()
    single, batched = node(keys), node(keys)
    for r in records:
        single.on_message(r.topic, r.data, r.log_time_ns)
    grouped = runs(records, size=10)
    assert sum(len(payloads) > 1 for _, payloads, _ in grouped) > 100  # batches indeed
    for key, payloads, t in grouped:
        batched.on_batch(key, payloads, t)
    a, b = single.summary({}), batched.summary({})
    assert a["rates_hz"]["ph/joints"]["messages"] > 300 and a["mapping"]["allegro"]
    assert a["latency_us"] == b["latency_us"] and a["rates_hz"] == b["rates_hz"] and a["drops"] == b["drops"]
    assert close(a["mapping"], b["mapping"])
    assert single.rejections.total == batched.rejections.total == 0


def test_a_bad_message_in_a_batch_is_rejected_alone() -> None:
    keys, records = recorded()
    commands = [r.data for r in records if r.topic == keys.command("allegro")][:10]
    mislabelled = JointCommand.FromString(commands[0])
    mislabelled.header.message_type = "handmap.MappingInfo"
    wrong_type = mislabelled.SerializeToString()
    bad = node(keys)
    bad.on_batch(keys.command("allegro"), [*commands[:4], b"\xff\xff not protobuf", wrong_type, *commands[4:]], 0)
    assert bad.rejections.counts == {"undecodable": 1, "wrong_type": 1}
    assert bad.metrics.streams["th/allegro/command"].count == 10
    assert bad.metrics.streams["th/allegro/command"].gaps == 0


def test_a_message_whose_figures_fail_is_rejected_alone() -> None:
    """A mapping info with a primary frame of the wrong length fails its quality figures; its batch's others count."""
    keys, records = recorded()
    commands = [r.data for r in records if r.topic == keys.command("allegro")][:10]
    infos = [MappingInfo.FromString(r.data) for r in records if r.topic == keys.mapping("allegro")]
    wanted = {JointCommand.FromString(c).lineage.source_seq for c in commands}
    infos = [i for i in infos if i.lineage.source_seq in wanted]
    assert len(infos) >= 8
    del infos[3].primary_positions[5:]
    metrics = node(keys)
    metrics.on_batch(keys.command("allegro"), commands, 0)
    metrics.on_batch(keys.mapping("allegro"), [i.SerializeToString() for i in infos], 0)
    assert metrics.rejections.counts == {"unprocessable": 1}
    assert metrics.metrics.streams["th/allegro/mapping"].count == len(infos)
    scored = metrics.metrics.quality["allegro"][1]
    assert sum(scored.joint_n.values()) + sum(scored.cart_n.values()) > 0
