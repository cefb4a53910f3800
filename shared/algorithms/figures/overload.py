"""Overload as a result: which streams fell below their requested rate, and which process was saturated.

One definition for `handmap run`, `bench pipeline` and `bench soak`. A stream is **overloaded** when it achieved
less than `OVERLOAD_SHARE` of its requested rate; the process named as saturated is the busiest one (CPU per
process over the run, % of one core), and every process at `SATURATED_CPU` or more. A completed run still exits 0:
the figures are its result, the warning is the first line of its summary.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

OVERLOAD_SHARE = 0.95  # [-] achieved / requested below this: overloaded
SATURATED_CPU = 90.0  # [% of a core] a process at this or more is saturated (one Python thread does the work)
# Streams whose requested rate is the source's: the PH frames of either side, keypoints, commands, mapping infos.
JUDGED = ("ph/joints", "ph/keypoints", "ph/left/joints", "ph/left/keypoints", "/command", "/mapping")


def judged(name: str) -> bool:
    return name in JUDGED[:4] or name.endswith(JUDGED[4:])


def overload_report(
    rates: dict[str, dict],
    cpu_percent: dict[str, float] | None = None,
    superseded: dict[str, int] | None = None,
    stale_holds: dict[str, int] | None = None,
    drops: dict[str, int] | None = None,
    late_ticks: int | None = None,
) -> dict:
    """`rates`: stream -> {"requested", "achieved"} [Hz] (streams without a requested rate are not judged);
    `cpu_percent`: process -> % of one core over the run; the other figures are reported as given (per hand,
    per stream). Returns {"overloaded": [streams], "streams": {...}, "saturated": [...], ...}."""
    streams = {}
    overloaded = []
    for name, r in sorted(rates.items()):
        requested = r.get("requested")
        if not requested or not judged(name):
            continue
        share = r["achieved"] / requested
        streams[name] = {"requested": requested, "achieved": round(r["achieved"], 1), "share": round(share, 3)}
        if share < OVERLOAD_SHARE:
            overloaded.append(name)
    cpu = dict(cpu_percent or {})
    busiest = sorted(cpu.items(), key=lambda item: -item[1])
    saturated = [name for name, share in busiest if share >= SATURATED_CPU] or [name for name, _ in busiest[:1]]
    return {
        "overloaded": overloaded,
        "streams": streams,
        "saturated": saturated if overloaded else [n for n, s in busiest if s >= SATURATED_CPU],
        "cpu_percent": cpu,
        "cpu_total_percent": round(sum(cpu.values()), 1),
        "cpus": os.cpu_count(),
        "superseded_frames": dict(superseded or {}),
        "stale_holds": dict(stale_holds or {}),
        "drops_by_stream": dict(drops or {}),
        "late_source_ticks": late_ticks,
    }


def warning_line(report: dict) -> str | None:
    """The summary's first line when a stream is overloaded, else None."""
    if not report["overloaded"]:
        return None
    parts = [
        f"{name} {report['streams'][name]['achieved']:.0f} of {report['streams'][name]['requested']:g} Hz "
        f"({100 * report['streams'][name]['share']:.0f} %)"
        for name in report["overloaded"]
    ]
    cpu = report["cpu_percent"]
    cpus = report["cpus"] or 1
    machine = f"machine {report['cpu_total_percent']:.0f} % of {100 * cpus} %"
    hot = [name for name in report["saturated"] if cpu.get(name, 0.0) >= SATURATED_CPU]
    if hot:
        where = f"; saturated: {', '.join(f'{n} {cpu[n]:.0f} %' for n in hot)} of a core ({machine})"
    elif report["saturated"]:
        busiest = report["saturated"][0]
        state = "saturated" if report["cpu_total_percent"] >= SATURATED_CPU * cpus else "not saturated"
        where = f"; {machine}: {state}, busiest process {busiest} {cpu[busiest]:.0f} % of a core"
    else:
        where = ""
    return f"OVERLOADED: {', '.join(parts)}{where}"


def counters_by_hand(status: Mapping, counter: str, prefix: str = "mapper-") -> dict[str, int]:
    """A counter of each service named `<prefix><hand>`, from the services' last ServiceStatus (name -> message
    or name -> counters dict)."""
    out = {}
    for name, s in sorted(status.items()):
        counters = s if isinstance(s, dict) else s.counters
        if name.startswith(prefix) and counter in counters:
            out[name.removeprefix(prefix)] = int(counters[counter])
    return out


def cpu_seconds(processes: dict) -> dict[str, float]:
    """User + system CPU time [s] of each psutil.Process (name -> process); a process gone reads as absent."""
    import psutil

    out = {}
    for name, p in processes.items():
        try:
            out[name] = sum(p.cpu_times()[:2])
        except psutil.Error:
            continue
    return out


def cpu_percent_between(start: dict[str, float], end: dict[str, float], seconds: float) -> dict[str, float]:
    return {n: round(100 * (end[n] - start[n]) / seconds, 1) for n in start if n in end and seconds > 0}
