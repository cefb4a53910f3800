"""A service's counts survive its restart: the session's figures add up the last status of each of its processes
(`started_ns` tells them apart), in process on the metrics node, with statuses as the services publish them."""

from __future__ import annotations

from pathlib import Path

from shared.nodes.metrics import MetricsNode
from shared.wire.messages import ServiceStatus, Stamper
from shared.wire.messages.status import ServiceStatuses
from shared.wire.recording.reader import decode_recorded, iter_recorded
from shared.wire.transport.keys import Keys

# A recording made before statuses carried `started_ns` (tests/data/recordings/README.md).
EXAMPLE = Path(__file__).resolve().parents[1] / "tests" / "data" / "recordings" / "before_hand_files"
S = 1_000_000_000  # [ns]
T0 = 1_800_000_000_000_000_000  # [ns]
MAPPER = "mapper-allegro"


def _status(
    stamper: Stamper,
    started_ns: int,
    t_ns: int,
    rejected: dict[str, int],
    counters: dict[str, int],
    final: bool = False,
) -> ServiceStatus:
    """A status of the mapper process started at `started_ns`, sent at `t_ns`, with what it counted so far."""
    status = ServiceStatus(
        service=MAPPER,
        started_ns=started_ns,
        uptime_s=(t_ns - started_ns) / S,
        final=final,
        rejected=rejected,
        counters=counters,
    )
    stamper.stamp(status, t_ns)
    return status


def _feed(node: MetricsNode, statuses: list[ServiceStatus]) -> None:
    for status in statuses:
        node.on_message(node.keys.status(status.service), status.SerializeToString(), status.header.stamp_ns)


def test_a_restarted_mappers_rejections_and_counters_add_up_in_the_summary() -> None:
    node = MetricsNode(Keys("restarts"), {}, "paradigmatic")
    first, second = Stamper(MAPPER), Stamper(MAPPER)  # each process's status outlet counts from 1
    started_1, started_2 = T0, T0 + 10 * S
    _feed(
        node,
        [
            _status(first, started_1, T0 + 1 * S, {"joint_count": 1}, {"commands_published": 100, "backlog_max": 3}),
            _status(first, started_1, T0 + 2 * S, {"joint_count": 2, "nonfinite": 1}, {"commands_published": 200}),
            # killed: no final status; the launcher starts the next process, which counts from 0
            _status(second, started_2, T0 + 11 * S, {"nonfinite": 1}, {"commands_published": 50, "backlog_max": 2}),
            _status(second, started_2, T0 + 12 * S, {"nonfinite": 4}, {"commands_published": 80}, final=True),
        ],
    )
    summary = node.summary({})
    assert summary["rejected_by_service"] == {MAPPER: {"joint_count": 2, "nonfinite": 5}}
    assert summary["rejected"] == 7 and summary["rejected_by_reason"] == {"joint_count": 2, "nonfinite": 5}
    assert summary["restarts_by_service"] == {MAPPER: 1}
    summed = node.metrics.status[MAPPER]
    assert summed.counters["commands_published"] == 280
    assert summed.final and summed.started_ns == started_2
    assert summed.uptime_s == 2.0 + 2.0  # each process's time up to its last status [s]


def test_the_order_statuses_arrive_in_does_not_matter_and_a_service_not_restarted_is_as_before() -> None:
    statuses = ServiceStatuses()
    old, new = Stamper(MAPPER), Stamper(MAPPER)
    newest_first = [
        _status(new, T0 + 10 * S, T0 + 11 * S, {"stale": 1}, {"input_done": 1, "backlog_max": 4}),
        _status(old, T0, T0 + 9 * S, {"stale": 2}, {"input_done": 0, "backlog_max": 9}),
    ]
    for status in newest_first:
        summed = statuses.add(status)
    assert dict(summed.rejected) == {"stale": 3}
    # A largest value is the largest of any process; a state is the newest process's.
    assert summed.counters["backlog_max"] == 9 and summed.counters["input_done"] == 1
    assert summed.header == newest_first[0].header and statuses.incarnations(MAPPER) == 2

    one = ServiceStatuses()
    stamper = Stamper(MAPPER)
    last = None
    for second in (1, 2, 3):
        last = _status(stamper, T0, T0 + second * S, {"stale": second}, {"commands_published": 10 * second})
        one.add(last)
    assert one[MAPPER] == last and one.incarnations(MAPPER) == 1 and list(one) == [MAPPER]


def test_statuses_recorded_before_the_field_read_as_one_process_each() -> None:
    """An old recording's statuses have no `started_ns`: each replaces the one before, as it always did."""
    statuses = ServiceStatuses()
    last: dict[str, ServiceStatus] = {}
    for record in iter_recorded(EXAMPLE / "session.mcap"):
        if record.schema == ServiceStatus.DESCRIPTOR.full_name:
            status = decode_recorded(record)
            assert status.started_ns == 0
            statuses.add(status)
            last[status.service] = status
    assert len(last) >= 5 and dict(statuses) == last
    assert all(statuses.incarnations(service) == 1 for service in last)
