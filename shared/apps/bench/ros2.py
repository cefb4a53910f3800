"""`handmap bench ros2`: the latency the ROS 2 hop adds, its losses and the ros2 service's CPU.

This process publishes Allegro joint commands on Zenoh at a fixed rate, the way a mapper does (latest-value
QoS), each with its publish time as its lineage's source stamp; the ros2 service (a real process, with a router)
republishes them as `sensor_msgs/JointState`, whose `header.stamp` is that stamp; a ROS 2 subscriber process
(`shared/apps/bench/ros2_listener.py`) notes the wall clock in its callback. Latency = callback time − publish
time, both `time.time_ns()` on this host; lost = published − received (after the last has had time to arrive).
CPU is the ros2 service's process over the measured part, in % of one core.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

import psutil

from shared.algorithms.figures.stats import percentiles_us
from shared.apps.launch.graph import Graph
from shared.apps.launch.supervisor import free_port
from shared.core.pacing import Ticker
from shared.models.hands import load_hand
from shared.nodes.ros2_bridge import default_command_topic
from shared.wire.messages import JointCommand
from shared.wire.transport.channels import Outlet

HAND = "allegro"
WARMUP_S = 1.0  # [s] published before the measured part: discovery settled, caches warm
START_S = 90.0  # [s] at most for the listener to discover the service
DRAIN_S = 5.0  # [s] at most for the last messages to arrive after the last publish


class ListenerProcess:
    """The ROS 2 subscriber process; its JSON lines as they come."""

    def __init__(self, topic: str, env: dict[str, str]):
        self.received: list[tuple[int, int]] = []  # (stamp_ns, received_ns)
        self.matched = threading.Event()
        self.cond = threading.Condition()
        self.popen = subprocess.Popen(
            [sys.executable, "-m", "shared.apps.bench.ros2_listener", f"joint_state:{topic}"],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None  # (started with stdout=PIPE)
        for line in self.popen.stdout:
            item = json.loads(line)
            if "matched" in item:
                self.matched.set()
                continue
            with self.cond:
                self.received.append((item["stamp_ns"], item["received_ns"]))
                self.cond.notify_all()

    def wait_for(self, stamps: set[int], timeout_s: float) -> None:
        with self.cond:
            self.cond.wait_for(lambda: stamps <= {s for s, _ in self.received}, timeout_s)

    def stop(self) -> None:
        self.popen.terminate()
        try:
            self.popen.wait(30)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()


def measure(rate: float, seconds: float) -> dict:
    """One run at `rate` [Hz] for `seconds` [s] measured."""
    session = f"benchros2{os.getpid()}"
    domain = str(1 + os.getpid() % 100)
    ros_env = {"ROS_DOMAIN_ID": domain, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    settings = {
        "HANDMAP_SESSION": session,
        "HANDMAP_ROUTER_PORT": str(free_port()),
        "HANDMAP_HANDS": HAND,
        "HANDMAP_RATE": str(rate),
        "HANDMAP_ROS2_TF": "off",
        "HANDMAP_ROS2_WAIT_SUBSCRIBERS": str(START_S),
        **ros_env,
    }
    listener = ListenerProcess(default_command_topic(HAND), {**os.environ, **ros_env})
    hand = load_hand(HAND)
    q = hand.mid_range().tolist()
    try:
        with Graph(services=["router", "ros2"], settings=settings, output=lambda *_: None) as graph:
            assert graph.session is not None  # (open inside `with graph`)
            service = psutil.Process(graph.supervisor.pid("ros2"))
            commands = Outlet(graph.session, graph.keys.command(HAND), "bench-ros2", latest_value=True)
            stop = threading.Event()
            ticker = Ticker(rate)
            warm = round(WARMUP_S * rate)
            total = warm + round(seconds * rate)
            measured: list[int] = []
            cpu_start = wall_start = 0.0
            while ticker.wait(stop) and ticker.tick <= total:
                if ticker.tick == warm + 1:
                    times = service.cpu_times()
                    cpu_start, wall_start = times.user + times.system, time.monotonic()
                command = JointCommand(hand=HAND, positions=q)
                command.lineage.source_stamp_ns = stamp = time.time_ns()
                commands.put(command)
                if ticker.tick > warm:
                    measured.append(stamp)
            times = service.cpu_times()
            cpu_s, wall_s = times.user + times.system - cpu_start, time.monotonic() - wall_start
            listener.wait_for(set(measured), DRAIN_S)
    finally:
        listener.stop()
    wanted = set(measured)
    latencies = [received - stamp for stamp, received in listener.received if stamp in wanted]
    stats = percentiles_us(latencies)
    return {
        "rate_hz": rate,
        "seconds": seconds,
        "published": len(measured),
        "received": len(latencies),
        "lost": len(wanted - {s for s, _ in listener.received}),
        "latency_us": {k: round(v, 1) for k, v in stats.items()},
        "late_ticks": ticker.late,
        "ros2_cpu_percent": round(100.0 * cpu_s / wall_s, 1),
    }


def run(rates: list[float], seconds: float, progress=None) -> dict:
    results = []
    for rate in rates:
        if progress:
            progress(f"bench ros2: {rate:g} Hz for {seconds:g} s ...")
        results.append(measure(rate, seconds))
    return {"hand": HAND, "runs": results}
