"""`handmap bench soak`: the whole graph (recorder and metrics logger included) at a fixed rate for minutes.

Reports what degrades only with time: drops per stream (from the metrics logger's summary of the session, which
sees every stream), end-to-end latency per window (from the simulator's receipts, decoded as they come so that
the benchmark's own memory stays flat), rejected inputs, and the resident memory of every process after the
warm-up, after the first window (the start growth is judged from) and at the end of every window.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import threading
import time
from collections import Counter, defaultdict, deque
from pathlib import Path

import psutil

from shared.algorithms.figures.overload import counters_by_hand, cpu_percent_between, cpu_seconds, overload_report
from shared.algorithms.figures.stats import Histogram
from shared.apps.launch.graph import Graph
from shared.apps.launch.supervisor import free_port
from shared.wire.messages import HandState, ServiceStatus, decode
from shared.wire.recording.reader import iter_recorded

WARMUP_S = 20.0  # imports, caches and allocator pools settle before the first memory reading
COMMAND_STREAMS = ("/command",)  # latest-value by design: a superseded command is not a loss
LOG_TAIL_LINES = 40  # per process, kept for the report of one that failed


class Windows:
    """End-to-end latency and command counts per window of `period_s`, from the state stream's receipts."""

    def __init__(self, period_s: float):
        self.period_s = period_s
        self.lock = threading.Lock()
        self.current = Histogram()
        self.rows: list[dict] = []
        self.started = time.monotonic()
        self.active = False

    def __call__(self, sample) -> None:
        if not self.active:
            return
        state = decode(sample.payload.to_bytes(), HandState)
        with self.lock:
            for r in state.receipts:
                self.current.add(r.received_ns - r.lineage.source_stamp_ns)

    def close_window(self) -> dict:
        with self.lock:
            h, self.current = self.current, Histogram()
        row = {
            "t_s": round(time.monotonic() - self.started, 1),
            "commands": h.count,
            "end_to_end_us": h.percentiles_us(),
        }
        self.rows.append(row)
        return row


def recorded_sequences(mcap: Path) -> dict[str, dict[str, int]]:
    """Per stream of the recording (its key below the session), from the messages' sequence numbers in arrival
    order: `messages`, `missing` (numbers never recorded between the first and the last), `duplicates` and
    `out_of_order` (a number below the one before). The recorder's view of the same streams the metrics logger's
    `drops_by_stream` counts, so that a loss in one observer's view only is told from a loss on the way."""
    seen: dict[str, set[int]] = defaultdict(set)
    out: dict[str, dict[str, int]] = defaultdict(lambda: {"messages": 0, "duplicates": 0, "out_of_order": 0})
    last: dict[str, int] = {}
    for record in iter_recorded(mcap):
        if not record.sequence:  # foxglove messages carry none
            continue
        stream = record.topic.split("/", 2)[2]
        row, seq = out[stream], record.sequence
        row["messages"] += 1
        if seq in seen[stream]:
            row["duplicates"] += 1
        seen[stream].add(seq)
        if seq < last.get(stream, 0):
            row["out_of_order"] += 1
        last[stream] = seq
    for stream, seqs in seen.items():
        out[stream]["missing"] = max(seqs) - min(seqs) + 1 - len(seqs)
    return dict(out)


def rss_mb(processes: dict[str, psutil.Process]) -> dict[str, float]:
    out = {}
    for name, p in processes.items():
        try:
            out[name] = round(p.memory_info().rss / 2**20, 1)
        except psutil.Error:
            out[name] = float("nan")
    return out


def run(hands: list[str], minutes: float, rate: float, mode: str, window_s: float, progress: bool) -> dict:
    session = f"soak{os.getpid()}"
    scratch = tempfile.TemporaryDirectory(prefix="handmap-soak-")
    settings = {
        "HANDMAP_SESSION": session,
        "HANDMAP_ROUTER_PORT": str(free_port()),
        "HANDMAP_RATE": str(rate),
        "HANDMAP_MODE": mode,
        "HANDMAP_SCENARIO": "tip_to_tip",
        "HANDMAP_OUT_DIR": scratch.name,
    }
    names = ["router", "source", "recorder", "metrics", *(f"{k}-{h}" for h in hands for k in ("mapper", "sim"))]
    windows = Windows(window_s)
    logs: dict[str, deque[str]] = defaultdict(lambda: deque(maxlen=LOG_TAIL_LINES))

    def keep(name: str, line: str) -> None:
        logs[name].append(line)

    with scratch, Graph(services=names, settings=settings, output=keep) as graph:
        assert graph.session is not None  # (open while the graph is up)
        processes = {n: psutil.Process(graph.supervisor.pid(n)) for n in names}
        subs = [graph.session.declare_subscriber(graph.keys.state(h), windows) for h in hands]
        status: dict[str, ServiceStatus] = {}

        def on_status(sample) -> None:
            message = decode(sample.payload.to_bytes(), ServiceStatus)
            status[message.service] = message

        subs.append(graph.session.declare_subscriber(graph.keys.status_all, on_status))
        time.sleep(WARMUP_S)
        memory_samples = [rss_mb(processes)]
        windows.active, windows.started = True, time.monotonic()
        cpu_start, measured_from = cpu_seconds(processes), time.monotonic()
        end = time.monotonic() + 60.0 * minutes
        while (now := time.monotonic()) < end:
            time.sleep(min(window_s, end - now))
            row = windows.close_window()
            row["memory_mb"] = rss_mb(processes)
            memory_samples.append(row["memory_mb"])
            if progress:
                e = row["end_to_end_us"]
                print(
                    f"soak {row['t_s']:7.1f} s  {row['commands']} commands  end to end p50 {e['p50']:.0f} "
                    f"p99 {e['p99']:.0f} max {e['max']:.0f} us",
                    file=sys.stderr,
                    flush=True,
                )
        memory_end = memory_samples[-1]
        cpu = cpu_percent_between(cpu_start, cpu_seconds(processes), time.monotonic() - measured_from)
        time.sleep(1.2)  # a status round after the last window
        # Allocator pools and caches fill during the first minutes (Python never returns its heap): growth is
        # judged from the end of the first window, the warm-up's reading kept beside it.
        memory_start = memory_samples[1] if len(memory_samples) > 2 else memory_samples[0]
        restarts = dict(Counter(name for name, _, _ in graph.supervisor.restart_log))
        for sub in subs:
            sub.undeclare()
        codes = graph.close()
        summary = json.loads((Path(scratch.name) / "summary.json").read_text())
        recorded = recorded_sequences(Path(scratch.name) / "session.mcap")
    reliable = {s: n for s, n in summary["drops_by_stream"].items() if not s.endswith(COMMAND_STREAMS)}
    recorded_reliable = {
        s: row for s, row in recorded.items() if not s.endswith(COMMAND_STREAMS) and not s.startswith("status/")
    }
    source = status.get("source")
    report = overload_report(
        summary["rates_hz"],
        cpu,
        superseded=counters_by_hand(status, "superseded_frames"),
        stale_holds=counters_by_hand(status, "stale_holds"),
        drops=summary["drops_by_stream"],
        late_ticks=source.counters.get("late_ticks") if source else None,
    )
    return {
        "hands": hands,
        "rate_hz": rate,
        "minutes": minutes,
        "windows": windows.rows,
        # The metrics logger's view (its summary's sequence gaps), and the recorder's of the same reliable streams:
        # a frame missing from one only was lost to that observer, not on the command path.
        "drops_reliable": int(sum(reliable.values())),
        "drops_by_stream": summary["drops_by_stream"],
        "drops_reliable_in_recording": int(sum(row["missing"] for row in recorded_reliable.values())),
        "recorded_by_stream": recorded_reliable,
        "rejected": summary["rejected"],
        "latency_us": summary["latency_us"],
        "rates_hz": {k: v for k, v in summary["rates_hz"].items() if not k.startswith("status/")},
        "memory_mb": {
            n: {
                "after_warmup": memory_samples[0][n],
                "start": memory_start[n],
                "end": memory_end[n],
                "growth_percent": round(100 * (memory_end[n] - memory_start[n]) / memory_start[n], 2),
            }
            for n in names
        },
        "restarts": restarts,
        "cpu_percent": cpu,
        "overload": report,
        "overloaded": report["overloaded"],
        "exit_codes": codes,
        # The last lines of every process that did not exit 0 (or restarted): why, without a rerun.
        "log_tail": {n: list(logs[n]) for n in names if codes.get(n) != 0 or n in restarts},
    }
