"""`handmap bench pipeline`: the real graph at a fixed rate, timed per stage from the messages' own stamps.

Stages (all from one command's lineage, as the simulator received it):
    source_to_mapper  PH frame published → mapper received it
    mapper_compute    the mapping itself (`Mapper.solve`, the velocity limit included)
    mapper_overhead   mapper received → command published, minus the mapping (decode, checks, encode)
    mapper_to_sim     command published → simulator received it
    end_to_end        PH frame published → simulator received the command
`queueing` tells the mapper's waiting apart from the transport: the share of mapped PH frames that the source
published while the mapper was still mapping the previous one, and source→mapper over the other frames alone.
Rates come from the publishers' stamps. The simulator's state (100 Hz) carries a receipt per command with the
command's and its PH frame's sequence and stamps, so this process subscribes to the state streams only and takes the PH
stream's rate from the lineage (the mapping stream is published right after each command, at its rate). Loss on
the reliable PH stream is checked by its recorded sequence (sessions), not here.
The floor is a bare two-hop Zenoh relay between processes (this process → relay process → this process) with
payloads of the PH frame's and the command's sizes, at the same rate, through the same kind of router.
"""

from __future__ import annotations

import itertools
import os
import struct
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict

import numpy as np
import psutil
import zenoh

from shared.algorithms.figures.overload import counters_by_hand, overload_report
from shared.algorithms.figures.stats import (
    percentiles_us,
    period_jitter_p99_us,
    rate_hz,
    sequence_gaps,
    stage_latencies_ns,
)
from shared.apps.launch.graph import Graph
from shared.apps.launch.supervisor import free_port
from shared.core.pacing import Ticker
from shared.models.hands import load_hand
from shared.models.hands.registry import load_config
from shared.runtime import cpu_latency
from shared.wire.messages import HandJoints, HandState, JointCommand, ServiceStatus, decode
from shared.wire.transport.keys import Keys

WARMUP_S = 1.0
RELAY_START_S = 60.0


class Capture:
    """Raw payloads per key with nothing done in the callback but appending: decoding happens afterwards."""

    def __init__(self) -> None:
        self.samples: dict[str, list[bytes]] = defaultdict(list)
        self.recording = False

    def __call__(self, sample: zenoh.Sample) -> None:
        if self.recording:
            self.samples[str(sample.key_expr)].append(sample.payload.to_bytes())


def payload_sizes(hand: str) -> tuple[int, int]:

    ph, th = load_hand("paradigmatic"), load_hand(hand)
    frame = HandJoints(hand=ph.name, positions=[0.123456789] * ph.nq, scenario="tip_to_tip", scenario_time_s=1.5)
    command = JointCommand(hand=th.name, positions=[0.123456789] * th.nq)
    for m in (frame, command):
        m.header.seq, m.header.stamp_ns, m.header.publisher = 123456, time.time_ns(), "mapper-" + th.name
        m.header.message_type = m.DESCRIPTOR.full_name
    command.lineage.source_seq, command.lineage.source_stamp_ns = 123456, time.time_ns()
    command.lineage.mapper_received_ns, command.lineage.mapper_compute_ns = time.time_ns(), 123456
    return frame.ByteSize(), command.ByteSize()


def measure_floor(rate: float, seconds: float, sizes: tuple[int, int], port: int) -> dict[str, float]:
    """Two inter-process hops of Zenoh between Python processes, nothing else."""
    session_name = f"floor{os.getpid()}"
    prefix = f"handmap/{session_name}/floor"
    env = {"HANDMAP_SESSION": session_name, "HANDMAP_ROUTER_PORT": str(port)}
    with Graph(services=["router"], settings=env, output=lambda *_: None) as graph:
        endpoint = f"tcp/127.0.0.1:{port}"
        relay = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "shared.apps.bench.relay",
                "--prefix",
                prefix,
                "--size",
                str(sizes[1]),
                "--connect",
                endpoint,
            ],
            stdout=subprocess.DEVNULL,
        )
        session = graph.session
        assert session is not None  # (open while the graph is up)
        try:
            latencies: list[int] = []

            def back(sample: zenoh.Sample) -> None:
                now = time.time_ns()
                (sent,) = struct.unpack("<q", sample.payload.to_bytes()[:8])
                latencies.append(now - sent)

            sub = session.declare_subscriber(f"{prefix}/out", back)
            pub = session.declare_publisher(
                f"{prefix}/in",
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True,
                reliability=zenoh.Reliability.RELIABLE,
            )
            # The relay is up when it echoes. (A liveliness token declared right after the relay opens its
            # session was missed by this side about one time in three: the data path is the test that counts.)
            deadline = time.monotonic() + RELAY_START_S
            while not latencies:
                if time.monotonic() > deadline or relay.poll() is not None:
                    raise RuntimeError(f"the floor relay did not answer (exit code {relay.poll()})")
                pub.put(struct.pack("<q", time.time_ns()))
                time.sleep(0.05)
            pad = bytes(max(0, sizes[0] - 8))
            stop = threading.Event()
            ticker = Ticker(rate)
            warm = round(WARMUP_S * rate)
            while ticker.wait(stop) and ticker.tick <= warm + seconds * rate:
                if ticker.tick == warm:
                    latencies.clear()
                pub.put(struct.pack("<q", time.time_ns()) + pad)
            time.sleep(0.1)
            sub.undeclare()
            pub.undeclare()
        finally:
            relay.terminate()
            relay.wait(10)
    return {"p50": percentiles_us(latencies)["p50"], "p99": percentiles_us(latencies)["p99"], "n": len(latencies)}


def measure_pipeline(
    hands: list[str],
    rate: float,
    seconds: float,
    port: int,
    mode: str,
    scenario: str,
    observers: bool = False,
    cpu_latency_us: int = cpu_latency.DEFAULT_US,
) -> dict:
    """The command path alone (router, source, a mapper and a simulator per hand) or, with `observers`, with the
    recorder and the metrics logger too (writing to a temporary folder), whose CPU share and backlog it reports."""

    session_name = f"bench{os.getpid()}"
    names = ["router", "source"]
    if observers:
        names += ["recorder", "metrics"]
    hand_names = [load_config(hand).name for hand in hands]  # what the keys carry; `hands` may be folders
    scratch = tempfile.TemporaryDirectory(prefix="handmap-bench-")
    settings = {
        "HANDMAP_OUT_DIR": scratch.name,
        "HANDMAP_SESSION": session_name,
        "HANDMAP_ROUTER_PORT": str(port),
        "HANDMAP_RATE": str(rate),
        "HANDMAP_MODE": mode,
        "HANDMAP_SCENARIO": scenario,
        "HANDMAP_CPU_LATENCY_US": str(cpu_latency_us),
    }
    keys = Keys(session_name)
    capture = Capture()
    status: dict[str, ServiceStatus] = {}

    def on_status(sample) -> None:
        message = decode(sample.payload.to_bytes(), ServiceStatus)
        status[message.service] = message

    with scratch, Graph(services=names, hands=hands, settings=settings, output=lambda *_: None) as graph:
        assert graph.session is not None  # (open while the graph is up)
        status_sub = graph.session.declare_subscriber(keys.status_all, on_status)
        names = [spec.name for spec in graph.specs]  # with each hand's mapper and simulator
        watched = {n: psutil.Process(graph.supervisor.pid(n)) for n in names}
        # Only the state streams (100 Hz): their receipts carry every command's lineage. A subscriber on the PH
        # stream would cost the source a second send per frame (measured: source→mapper p50 +170 µs at 1 kHz).
        subs = [graph.session.declare_subscriber(keys.state(hand), capture) for hand in hand_names]
        time.sleep(WARMUP_S)
        cpu_start = {n: sum(p.cpu_times()[:2]) for n, p in watched.items()}
        capture.recording = True
        time.sleep(seconds)
        capture.recording = False
        cpu = {n: round(100 * (sum(p.cpu_times()[:2]) - cpu_start[n]) / seconds, 1) for n, p in watched.items()}
        for sub in subs:
            sub.undeclare()
        time.sleep(1.2)  # one more status round
        status_sub.undeclare()
    out = analyse(capture.samples, keys, hand_names, rate, seconds, graph.exit_codes)
    out["cpu_percent"] = cpu  # per process over the measured window [% of one core]
    out["stale_holds"] = counters_by_hand(status, "stale_holds")
    report = overload_report(
        {s: {"requested": rate, "achieved": hz} for s, hz in out["achieved_hz"].items()},
        cpu,
        superseded={"all hands": out["superseded_frames"]},
        stale_holds=out["stale_holds"],
        drops=out["drops_by_stream"],
        late_ticks=status["source"].counters.get("late_ticks") if "source" in status else None,
    )
    out["overload"] = report
    out["overloaded"] = report["overloaded"]
    if observers:
        out["observers"] = {
            n: {k: v for k, v in status[n].counters.items()} for n in ("recorder", "metrics") if n in status
        }
    return out


def analyse(samples: dict[str, list[bytes]], keys: Keys, hands: list[str], rate: float, seconds: float, codes) -> dict:
    stages: dict[str, list[int]] = defaultdict(list)
    achieved: dict[str, float] = {}
    jitter: dict[str, float] = {}
    drops: dict[str, int] = {}
    compute: list[int] = []
    frames: dict[int, int] = {}  # PH frames named in any command's lineage: seq -> stamp
    superseded = 0
    queued = 0
    unqueued_hop: list[int] = []
    for hand in hands:
        states = [decode(p, HandState) for p in samples.get(keys.state(hand), [])]
        achieved[f"th/{hand}/state"] = rate_hz([s.header.stamp_ns for s in states])
        drops[f"th/{hand}/state"] = sequence_gaps([s.header.seq for s in states])
        receipts = [r for s in states for r in s.receipts]
        achieved[f"th/{hand}/command"] = rate_hz([r.command_stamp_ns for r in receipts])
        achieved[f"th/{hand}/mapping"] = achieved[f"th/{hand}/command"]  # published right after each command
        jitter[f"th/{hand}/command"] = period_jitter_p99_us([r.command_stamp_ns for r in receipts], rate)
        drops[f"th/{hand}/command"] = sequence_gaps([r.command_seq for r in receipts])
        # PH frames the mapper skipped because a newer one arrived while it was mapping: by design, not a loss
        # of any stream (the recorder still gets every frame), so counted apart from the drops.
        superseded += sequence_gaps([r.lineage.source_seq for r in receipts])
        compute.extend(r.lineage.mapper_compute_ns for r in receipts)
        # A PH frame published before the mapper had published the previous command waited for the mapper: its
        # source→mapper time is partly queueing, not transport (the mapper is busy during long IK frames).
        ordered = sorted(receipts, key=lambda r: r.command_seq)
        for previous, r in itertools.pairwise(ordered):
            if r.lineage.source_stamp_ns < previous.command_stamp_ns:
                queued += 1
            else:
                unqueued_hop.append(r.lineage.mapper_received_ns - r.lineage.source_stamp_ns)
        for r in receipts:
            frames[r.lineage.source_seq] = r.lineage.source_stamp_ns
            for stage, value in stage_latencies_ns(r).items():
                stages[stage].append(value)
    if len(frames) > 1:
        # The source's rate from its first and last mapped frame (seq and stamp), whatever was skipped between;
        # its jitter from the periods between consecutive frames that were both mapped.
        seqs = np.array(sorted(frames))
        stamps = np.array([frames[q] for q in seqs])
        span_s = (stamps[-1] - stamps[0]) / 1e9
        achieved["ph/joints"] = float((seqs[-1] - seqs[0]) / span_s) if span_s > 0 else 0.0
        consecutive = np.diff(seqs) == 1
        periods = np.diff(stamps)[consecutive].astype(float)
        if periods.size:
            jitter["ph/joints"] = float(np.percentile(np.abs(periods - 1e9 / rate), 99) / 1e3)
    e2e = percentiles_us(stages["end_to_end"])
    unqueued = percentiles_us(unqueued_hop)
    return {
        "rate_hz": rate,
        "seconds": seconds,
        "hands": hands,
        "end_to_end_us": e2e,
        "stages_us": {k: {"p50": percentiles_us(v)["p50"], "p99": percentiles_us(v)["p99"]} for k, v in stages.items()},
        "mapper_compute_us": {k: percentiles_us(compute)[k] for k in ("p50", "p99")},
        "achieved_hz": achieved,
        "jitter_p99_us": jitter,
        "drops": int(sum(drops.values())),
        "drops_by_stream": drops,
        "superseded_frames": superseded,
        "queueing": {
            "share": queued / max(1, queued + len(unqueued_hop)),
            "source_to_mapper_unqueued_us": {"p50": unqueued["p50"], "p99": unqueued["p99"]},
        },
        "commands": len(stages["end_to_end"]),
        "exit_codes": codes,
    }


def progress(line: str) -> None:
    """What the benchmark is doing, on stderr (stdout is the result's, `--json` included)."""
    print(f"bench pipeline: {line}", file=sys.stderr, flush=True)


def run(
    hands: list[str],
    rate: float = 1000.0,
    seconds: float = 10.0,
    mode: str = "workspace",
    scenario: str = "tip_to_tip",
    floor_seconds: float | None = None,
    observers: bool = False,
    cpu_latency_us: int = cpu_latency.DEFAULT_US,
) -> dict:
    """With `cpu_latency_us` ≥ 0 the command-path services hold that CPU wakeup latency (shared/runtime/cpu_latency.py);
    this process holds it too, so that the floor is measured in the same machine state."""
    sizes = payload_sizes(hands[0])
    floor_s = floor_seconds or min(seconds, 10.0)
    with cpu_latency.cpu_latency(cpu_latency_us) as held:
        progress(f"measuring the floor: a bare two-hop Zenoh relay at {rate:g} Hz for {floor_s:g} s")
        floor = measure_floor(rate, floor_s, sizes, free_port())
        progress(f"bringing the graph up, then measuring {seconds:g} s")
        out = measure_pipeline(hands, rate, seconds, free_port(), mode, scenario, observers, cpu_latency_us)
    out["cpu_latency"] = held
    out["floor_two_hop_us"] = {"p50": floor["p50"], "p99": floor["p99"]}
    out["ratio_p50"] = out["end_to_end_us"]["p50"] / (floor["p50"] + out["mapper_compute_us"]["p50"])
    out["payload_bytes"] = {"ph_frame": sizes[0], "command": sizes[1]}
    return out
