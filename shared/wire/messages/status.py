"""The services' statuses summed over each service's incarnations.

A service's `ServiceStatus` holds what its process has counted since it started. When the launcher restarts a
service that died, the new process counts from 0: taking its status alone would forget what its predecessor
rejected and did. Each process stamps its statuses with its start (`started_ns`), and what a service did in the
session is the sum of the last status of each of its incarnations.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

from shared.wire.messages.handmap_pb2 import ServiceStatus

# Counters that are not counts of events, and how incarnations combine them: a largest value (`backlog_max`) is
# the largest of any incarnation; a state (`input_done`) is the newest incarnation's.
MAXIMUM_SUFFIX = "_max"
STATE_SUFFIX = "_done"


class ServiceStatuses(Mapping[str, ServiceStatus]):
    """service name -> its status summed over its incarnations (`add` each status as it arrives, in any order).

    The summed status: `rejected` and the counters added up (maxima and states as above), `uptime_s` the time
    every incarnation ran [s], `header`, `started_ns` and `final` the newest incarnation's. Statuses without
    `started_ns` (publishers older than the field) are one incarnation, each replacing the one before."""

    def __init__(self) -> None:
        self._last: dict[str, dict[int, ServiceStatus]] = {}  # service -> started_ns -> its newest status
        self._summed: dict[str, ServiceStatus] = {}

    def add(self, status: ServiceStatus) -> ServiceStatus:
        """Take one status; returns its service's summed status."""
        incarnations = self._last.setdefault(status.service, {})
        incarnations[status.started_ns] = status
        summed = incarnations[status.started_ns] if len(incarnations) == 1 else _sum(incarnations)
        self._summed[status.service] = summed
        return summed

    def incarnations(self, service: str) -> int:
        """How many processes of `service` sent a status (1 + its restarts seen)."""
        return len(self._last.get(service, {}))

    def __getitem__(self, service: str) -> ServiceStatus:
        return self._summed[service]

    def __iter__(self) -> Iterator[str]:
        return iter(self._summed)

    def __len__(self) -> int:
        return len(self._summed)


def _sum(incarnations: Mapping[int, ServiceStatus]) -> ServiceStatus:
    ordered = [incarnations[started] for started in sorted(incarnations)]
    newest = ordered[-1]
    summed = ServiceStatus(
        service=newest.service,
        started_ns=newest.started_ns,
        final=newest.final,
        uptime_s=sum(s.uptime_s for s in ordered),
    )
    summed.header.CopyFrom(newest.header)
    for status in ordered:
        for reason, n in status.rejected.items():
            summed.rejected[reason] += n
        for name, value in status.counters.items():
            if name.endswith(MAXIMUM_SUFFIX):
                summed.counters[name] = max(summed.counters.get(name, 0), value)
            elif name.endswith(STATE_SUFFIX):
                summed.counters[name] = value  # `ordered` is oldest first: the newest incarnation's stays
            else:
                summed.counters[name] += value
    return summed
