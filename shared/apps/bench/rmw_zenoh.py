"""`handmap bench ros2 --rmw-zenoh`: the ROS 2 path without a bridge, the mapper's `--ros2-keys`.

A graph of router, source and one mapper (HAND, mapping mode `joint`, so the mapper's own work is small beside
what the option adds) plays at a fixed rate. With `--ros2-keys`, the mapper puts each command as a
`sensor_msgs/JointState` on rmw_zenoh's key; a Zenoh process standing in for an rmw_zenoh node
(`shared/apps/bench/rmw_zenoh_listener.py`: no rmw_zenoh exists on this machine) takes each one and decodes its
CDR with rclpy's deserializer. Latency = the stand-in's time after the decode − the attachment's source timestamp,
which the mapper takes just before the put, both `time.time_ns()` on this host. Lost = the sequence numbers
missing from the attachments over the measured window. The mapper's CPU [% of one core] over the window, with the
option and, in a run of its own at the same rate, without it.
"""

from __future__ import annotations

import os
import threading
import time

import psutil

from shared.algorithms.figures.stats import percentiles_us
from shared.apps.bench.json_lines import JsonLinesChild
from shared.apps.launch.graph import Graph
from shared.apps.launch.supervisor import free_port
from shared.nodes.ros2_bridge import default_command_topic
from shared.wire.messages import ServiceStatus, decode

HAND = "allegro"
MODE = "joint"
WARMUP_S = 1.0  # [s] after the stand-in has seen the publisher and before the measured window
START_S = 90.0  # [s] at most for the stand-in to see the publisher's liveliness token
DRAIN_S = 5.0  # [s] at most for the window's last messages to reach the stand-in


class StandIn(JsonLinesChild):
    """The rmw_zenoh node stand-in as a process: `matched` once it sees the publisher, (seq, stamp, receipt) of
    every message once stopped."""

    def __init__(self, connect: str, domain: int, topic: str, capacity: int):
        self.count = 0
        self.received: list[tuple[int, int, int]] = []
        super().__init__("shared.apps.bench.rmw_zenoh_listener", [connect, str(domain), topic, str(capacity)])

    def on_item(self, item: dict) -> None:
        if "seq" in item:
            self.received = list(zip(item["seq"], item["stamps_ns"], item["received_ns"]))
        else:
            with self.cond:
                self.count = item["count"]
                self.cond.notify_all()

    def wait_count(self, n: int, timeout_s: float) -> None:
        with self.cond:
            self.cond.wait_for(lambda: self.count >= n, timeout_s)


class CommandCount:
    """The mapper's `commands_published` counter as its statuses (one a second) bring it: (stamp [ns], count)."""

    def __init__(self, graph: Graph):
        self.counts: list[tuple[int, int]] = []
        assert graph.session is not None  # (open inside `with graph`)
        graph.session.declare_subscriber(graph.keys.status(f"mapper-{HAND}"), self._on_status)

    def _on_status(self, sample) -> None:
        status = decode(sample.payload.to_bytes(), ServiceStatus)
        self.counts.append((status.header.stamp_ns, status.counters.get("commands_published", 0)))

    def rate_hz(self, start_ns: int, end_ns: int) -> float:
        """Commands a second between the first and the last status within [start_ns, end_ns)."""
        inside = [c for c in self.counts if start_ns <= c[0] < end_ns]
        if len(inside) < 2:
            return float("nan")
        (t0, n0), (t1, n1) = inside[0], inside[-1]
        return (n1 - n0) * 1e9 / (t1 - t0)


def _cpu_s(process: psutil.Process) -> float:
    times = process.cpu_times()
    return times.user + times.system


def run_graph(rate: float, seconds: float, ros2_keys: bool) -> dict:
    """One graph at `rate` [Hz] for `seconds` [s] measured: the mapper's CPU, and with `ros2_keys` the
    stand-in's latencies and losses."""
    domain = 1 + os.getpid() % 100
    port = free_port()
    settings = {
        "HANDMAP_SESSION": f"benchrmwz{os.getpid()}",
        "HANDMAP_ROUTER_PORT": str(port),
        "HANDMAP_RATE": str(rate),
        "HANDMAP_MODE": MODE,
        "HANDMAP_ROS2_KEYS": "on" if ros2_keys else "off",
        "ROS_DOMAIN_ID": str(domain),
    }
    capacity = round(rate * (seconds + WARMUP_S + START_S + DRAIN_S))
    standin = StandIn(f"tcp/127.0.0.1:{port}", domain, default_command_topic(HAND), capacity) if ros2_keys else None
    stop = threading.Event()
    try:
        with Graph(services=["router", "source", f"mapper-{HAND}"], settings=settings, output=lambda *_: None) as graph:
            mapper = psutil.Process(graph.supervisor.pid(f"mapper-{HAND}"))
            commands = CommandCount(graph)
            if standin is not None and not standin.matched.wait(START_S):
                raise RuntimeError("the rmw_zenoh stand-in never saw the mapper's publisher token")
            stop.wait(WARMUP_S)
            cpu_start, wall_start, start_ns = _cpu_s(mapper), time.monotonic(), time.time_ns()
            stop.wait(seconds)
            cpu_s, wall_s, end_ns = _cpu_s(mapper) - cpu_start, time.monotonic() - wall_start, time.time_ns()
            if standin is not None:  # a period past the window's end: its last messages have arrived
                standin.wait_count(standin.count + round(rate * 0.05) + 1, DRAIN_S)
    finally:
        if standin is not None:
            standin.stop()
    out: dict = {
        "mapper_cpu_percent": round(100.0 * cpu_s / wall_s, 1),
        "commands_hz": round(commands.rate_hz(start_ns, end_ns), 1),  # what the mapper achieved, for the CPU's sake
    }
    if standin is not None:
        window = [(seq, received - stamp) for seq, stamp, received in standin.received if start_ns <= stamp < end_ns]
        seqs = sorted({seq for seq, _ in window})
        out.update(
            received=len(window),
            lost=(seqs[-1] - seqs[0] + 1 - len(seqs)) if seqs else 0,
            latency_us={k: round(v, 1) for k, v in percentiles_us([lat for _, lat in window]).items()},
        )
    return out


def measure(rate: float, seconds: float) -> dict:
    """The rmw_zenoh path at `rate` [Hz]: a graph with `--ros2-keys`, then one without (the mapper's CPU)."""
    with_keys = run_graph(rate, seconds, ros2_keys=True)
    without = run_graph(rate, seconds, ros2_keys=False)
    return {
        "rate_hz": rate,
        "seconds": seconds,
        "mode": MODE,
        "received": with_keys["received"],
        "lost": with_keys["lost"],
        "latency_us": with_keys["latency_us"],
        "mapper_cpu_percent": with_keys["mapper_cpu_percent"],
        "mapper_cpu_percent_without": without["mapper_cpu_percent"],
        "commands_hz": with_keys["commands_hz"],
        "commands_hz_without": without["commands_hz"],
    }
