"""`handmap bench ros2`: the latency the ROS 2 hop adds, its losses and the ros2 service's CPU.

This process publishes Allegro joint commands on Zenoh at a fixed rate, the way a mapper does (latest-value
QoS), each with its publish time as its lineage's source stamp; the ros2 service (a real process, with a router)
republishes them as `sensor_msgs/JointState`, whose `header.stamp` is that stamp; a ROS 2 subscriber process
(`shared/apps/bench/ros2_listener.py`) notes the wall clock in its callback. Latency = callback time − publish
time, both `time.time_ns()` on this host; lost = published − received (after the last has had time to arrive),
split by the service's own count of what it forwarded into the Zenoh hop's (the command's latest-value QoS drops
when congested) and the ROS hop's.
CPU is the ros2 service's process over the measured part, in % of one core.

With `--end-to-end`, a whole session as well (`measure_end_to_end`): the PH frame's capture to the ROS 2
subscriber's callback, beside the same frames' end to end to the simulator.
"""

from __future__ import annotations

import os
import threading
import time

import psutil

from shared.algorithms.figures.stats import percentiles_us, stage_latencies_ns
from shared.apps.bench.json_lines import JsonLinesChild
from shared.apps.launch.graph import Graph
from shared.apps.launch.supervisor import free_port
from shared.core.pacing import Ticker
from shared.models.hands import load_hand
from shared.nodes.ros2_bridge import default_command_topic
from shared.runtime import cpu_latency
from shared.wire.messages import HandState, JointCommand, ServiceStatus, decode
from shared.wire.transport.channels import Outlet

HAND = "allegro"
WARMUP_S = 1.0  # [s] published before the measured part: discovery settled, caches warm
START_S = 90.0  # [s] at most for the listener to discover the service
DRAIN_S = 5.0  # [s] at most for the last messages to arrive after the last publish
E2E_MODE = "joint"  # the session's mapping for the end to end: the cheapest, so the mapper is not the figure
STATUS_WAIT_S = 3.0  # [s] at most for the service's next status (one a second) after the drain


class ListenerProcess(JsonLinesChild):
    """The ROS 2 subscriber process in its `--stamps` mode: progress while it runs, every (stamp, receive time)
    once it stops."""

    def __init__(self, topic: str, capacity: int, env: dict[str, str]):
        self.received: list[tuple[int, int]] = []  # (stamp_ns, received_ns), filled by stop()
        self.last_stamp_ns = 0
        self._dump: dict | None = None
        super().__init__("shared.apps.bench.ros2_listener", ["--stamps", str(capacity), f"joint_state:{topic}"], env)

    def on_item(self, item: dict) -> None:
        if "stamps_ns" in item:
            self._dump = item
        else:
            with self.cond:
                self.last_stamp_ns = item["last_stamp_ns"]
                self.cond.notify_all()

    def wait_for(self, last_stamp_ns: int, timeout_s: float) -> None:
        """Until the listener has received the message stamped `last_stamp_ns` (they arrive in order), or the
        timeout [s]."""
        with self.cond:
            self.cond.wait_for(lambda: self.last_stamp_ns == last_stamp_ns, timeout_s)

    def stop(self) -> None:
        super().stop()
        if self._dump is not None:
            self.received = list(zip(self._dump["stamps_ns"], self._dump["received_ns"]))


class ForwardedCount:
    """The ros2 service's count of commands it published on ROS (its status counter), as the statuses come."""

    def __init__(self, graph: Graph):
        self.cond = threading.Condition()
        self.latest: tuple[float, int] | None = None  # (time.monotonic() at arrival, count)
        assert graph.session is not None  # (open inside `with graph`)
        graph.session.declare_subscriber(graph.keys.status("ros2"), self._on_status)

    def _on_status(self, sample) -> None:
        status = decode(sample.payload.to_bytes(), ServiceStatus)
        with self.cond:
            self.latest = (time.monotonic(), status.counters.get(f"ros_commands_{HAND}", 0))
            self.cond.notify_all()

    def after(self, since: float, timeout_s: float) -> int | None:
        """The count of the first status that arrives after `since` [time.monotonic(), s], or None."""
        with self.cond:
            if self.cond.wait_for(lambda: self.latest is not None and self.latest[0] > since, timeout_s):
                return self.latest[1]  # type: ignore[index]
        return None


def measure(rate: float, seconds: float, cpu_latency_us: int = cpu_latency.DEFAULT_US) -> dict:
    """One run at `rate` [Hz] for `seconds` [s] measured, the ros2 service holding the CPU wakeup latency
    `cpu_latency_us` [µs] (negative: no request)."""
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
        "HANDMAP_CPU_LATENCY_US": str(cpu_latency_us),
        **ros_env,
    }
    warm = round(WARMUP_S * rate)
    total = warm + round(seconds * rate)
    listener = ListenerProcess(default_command_topic(HAND), total, {**os.environ, **ros_env})
    hand = load_hand(HAND)
    q = hand.mid_range().tolist()
    try:
        with Graph(services=["router", "ros2"], settings=settings, output=lambda *_: None) as graph:
            assert graph.session is not None  # (open inside `with graph`)
            service = psutil.Process(graph.supervisor.pid("ros2"))
            forwarded = ForwardedCount(graph)
            commands = Outlet(graph.session, graph.keys.command(HAND), "bench-ros2", latest_value=True)
            stop = threading.Event()
            ticker = Ticker(rate)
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
            listener.wait_for(measured[-1], DRAIN_S)
            service_count = forwarded.after(time.monotonic(), STATUS_WAIT_S)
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
        # Where the lost ones went, over the whole run (warm-up too): the command's own Zenoh QoS (latest value,
        # dropped when congested, as a mapper publishes) before the service, or the reliable ROS hop after it.
        "lost_zenoh": None if service_count is None else total - service_count,
        "lost_ros": None if service_count is None else service_count - len(listener.received),
        "latency_us": {k: round(v, 1) for k, v in stats.items()},
        "late_ticks": ticker.late,
        "ros2_cpu_percent": round(100.0 * cpu_s / wall_s, 1),
    }


def measure_end_to_end(
    rate: float, seconds: float, mode: str = E2E_MODE, cpu_latency_us: int = cpu_latency.DEFAULT_US
) -> dict:
    """A session's end to end to ROS 2 beside its end to end to the simulator, at `rate` [Hz] for `seconds` [s]:
    the graph (router, source, the mapper and the simulator of HAND, the ros2 service) and the ROS 2 subscriber
    process. From the PH frame's capture (the command's lineage `source_stamp_ns`, which the service makes the
    JointState's `header.stamp`) to the subscriber's callback, and to the simulator's receipt (its states'
    receipts, `stage_latencies_ns`), over the commands of the PH frames taken in the same measured window."""
    session = f"benchros2e2e{os.getpid()}"
    ros_env = {"ROS_DOMAIN_ID": str(1 + (os.getpid() + 50) % 100), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    settings = {
        "HANDMAP_SESSION": session,
        "HANDMAP_ROUTER_PORT": str(free_port()),
        "HANDMAP_RATE": str(rate),
        "HANDMAP_MODE": mode,
        "HANDMAP_ROS2_TF": "off",
        "HANDMAP_ROS2_PH_TOPIC": "none",
        "HANDMAP_ROS2_WAIT_SUBSCRIBERS": str(START_S),
        "HANDMAP_CPU_LATENCY_US": str(cpu_latency_us),
        **ros_env,
    }
    capacity = round(rate * (seconds + WARMUP_S + START_S))
    listener = ListenerProcess(default_command_topic(HAND), capacity, {**os.environ, **ros_env})
    receipts: list[bytes] = []
    window = {"open": False}
    try:
        with Graph(
            services=["router", "source", "ros2"], hands=[HAND], settings=settings, output=lambda *_: None
        ) as graph:
            assert graph.session is not None  # (open inside `with graph`)

            def on_state(sample) -> None:
                if window["open"]:
                    receipts.append(sample.payload.to_bytes())

            sub = graph.session.declare_subscriber(graph.keys.state(HAND), on_state)
            stop = threading.Event()
            stop.wait(WARMUP_S)
            start_ns = time.time_ns()
            window["open"] = True
            stop.wait(seconds)
            end_ns = time.time_ns()
            stop.wait(DRAIN_S / 5)  # the window's last commands reach both ends
            window["open"] = False
            sub.undeclare()
    finally:
        listener.stop()
    in_window = lambda stamp: start_ns <= stamp < end_ns  # noqa: E731
    ros = [received - stamp for stamp, received in listener.received if in_window(stamp)]
    sim = [
        stage_latencies_ns(r)["end_to_end"]
        for payload in receipts
        for r in decode(payload, HandState).receipts
        if in_window(r.lineage.source_stamp_ns)
    ]
    return {
        "rate_hz": rate,
        "seconds": seconds,
        "mode": mode,
        "ros_received": len(ros),
        "sim_receipts": len(sim),
        "ros_end_to_end_us": {k: round(v, 1) for k, v in percentiles_us(ros).items()},
        "sim_end_to_end_us": {k: round(v, 1) for k, v in percentiles_us(sim).items()},
    }


def run(
    rates: list[float],
    seconds: float,
    progress=None,
    end_to_end: bool = False,
    rmw_zenoh: bool = False,
    bridge: bool = True,
    cpu_latency_us: int = cpu_latency.DEFAULT_US,
) -> dict:
    """The hop at each rate (unless not `bridge`); with `end_to_end`, a session's end to end to ROS and to the
    simulator too; with `rmw_zenoh`, the path without a bridge (the mapper's --ros2-keys, shared/apps/bench/
    rmw_zenoh.py). The services hold the CPU wakeup latency `cpu_latency_us` [µs] (negative: none), as in a
    session: an idle CPU woken from a halt makes each hop's wake-up part of the latency."""
    results, sessions, direct = [], [], []
    for rate in rates if bridge else []:
        if progress:
            progress(f"bench ros2: {rate:g} Hz for {seconds:g} s ...")
        results.append(measure(rate, seconds, cpu_latency_us))
    for rate in rates if rmw_zenoh else []:
        from shared.apps.bench import rmw_zenoh as rmw_zenoh_path

        if progress:
            progress(f"bench ros2: rmw_zenoh's keys at {rate:g} Hz for {seconds:g} s, with and without --ros2-keys ...")
        direct.append(rmw_zenoh_path.measure(rate, seconds))
    for rate in rates if end_to_end else []:
        if progress:
            progress(f"bench ros2: a session at {rate:g} Hz for {seconds:g} s, end to end to ROS and to the sim ...")
        sessions.append(measure_end_to_end(rate, seconds, cpu_latency_us=cpu_latency_us))
    out: dict = {"hand": HAND, "cpu_latency_us": cpu_latency_us, "runs": results}
    if end_to_end:
        out["end_to_end"] = sessions
    if rmw_zenoh:
        out["rmw_zenoh"] = direct
    return out
