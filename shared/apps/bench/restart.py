"""`handmap bench restart`: how long a killed service leaves the robot without commands.

A running graph (router, source at `rate`, the hand's mapper and simulator; with `--service ros2` the ros2 service
and a real rclpy subscriber process too): the live mapper (or ros2 service) is SIGKILLed `repeats` times, each once
the commands flow steadily again. Per kill, the gap is the kill to the first command that only the new process
can have published:
- mapper: the first command on Zenoh (this process's subscriber) stamped after the kill (`header.stamp_ns`);
- ros2: the first `sensor_msgs/JointState` the ROS 2 subscriber's callback gets whose `header.stamp` (the PH
  frame's capture) is after the kill: that frame reached ROS through the new process.
Where the time goes, per kill, from the launcher's log of the death and the new process's own lines (each noted
when this process reads it from the launcher's pipe, [ms] after the kill): `detected` (the launcher saw the death),
`spawned` (the new process exists, psutil's create time: 10 ms steps), `imported` (its config line: imports done,
options parsed), `built` (the mapper's model loaded / the ROS 2 node made), `ready` (liveliness token declared),
`first` (the gap itself). With a warm standby (`shared/apps/launch/standby.py`) the new process is the standby,
already up: `taken_over` (its line that it took over) replaces the start-up lines.
"""

from __future__ import annotations

import os
import signal
import tempfile
import threading
import time
from collections.abc import Callable

import psutil

from shared.algorithms.figures.stats import percentiles_us
from shared.apps.launch.graph import Graph
from shared.apps.launch.supervisor import free_port
from shared.models.hands.registry import load_config
from shared.nodes.ros2_bridge import default_command_topic
from shared.runtime.standby import standby_name
from shared.wire.messages import JointCommand, decode

SERVICES = ("mapper", "ros2")
SETTLE_S = 1.0  # [s] commands flowing again for this long before the next kill
GIVE_UP_S = 60.0  # [s] a kill whose commands do not come back within this fails the benchmark
START_S = 90.0  # [s] at most for the ROS 2 subscriber to discover the service at the start
# The new process's lines that mark its phases, by the text they start with (after the log prefix).
MARKS = {"imported": " config {", "built": (" mapping ", " ROS 2 node "), "ready": ": ready", "taken_over": "took over"}


class Lines:
    """The launcher's output lines with the time this process read each (time.time_ns())."""

    def __init__(self) -> None:
        self.lines: list[tuple[int, str, str]] = []
        self.lock = threading.Lock()

    def __call__(self, name: str, line: str) -> None:
        with self.lock:
            self.lines.append((time.time_ns(), name, line))

    def since(self, t_ns: int, name: str) -> list[tuple[int, str]]:
        with self.lock:
            return [(t, line) for t, n, line in self.lines if t >= t_ns and n == name]


class FirstAfter:
    """The receive time of the first command stamped after a given time, on Zenoh (the mapper's gap)."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.after_ns = 0
        self.first: int | None = None
        self.count = 0  # commands received since `arm`

    def __call__(self, sample) -> None:
        received = time.time_ns()
        command = decode(sample.payload.to_bytes(), JointCommand)
        with self.cond:
            if command.header.stamp_ns > self.after_ns:
                if self.first is None:
                    self.first = received
                self.count += 1
                self.cond.notify_all()

    def arm(self, after_ns: int) -> None:
        with self.cond:
            self.after_ns, self.first, self.count = after_ns, None, 0

    def wait(self, count: int, timeout_s: float) -> int | None:
        with self.cond:
            self.cond.wait_for(lambda: self.count >= count, timeout_s)
            return self.first


def kill_once(graph: Graph, target: str, first: FirstAfter, listener) -> dict:
    """SIGKILL `target`'s live process; return once a command of the new one has come (on Zenoh, or on ROS)."""
    pid = graph.supervisor.pid(target)
    assert pid is not None, f"{target} is not running"
    killed_ns = time.time_ns()
    first.arm(killed_ns)
    os.kill(pid, signal.SIGKILL)
    kill: dict = {"killed_pid": pid, "killed_ns": killed_ns}
    if listener is None:
        got = first.wait(1, GIVE_UP_S)
        if got is None:
            raise RuntimeError(f"no command within {GIVE_UP_S:g} s of killing {target}")
        kill["gap_ms"] = round((got - killed_ns) / 1e6, 1)
    else:
        with listener.cond:
            if not listener.cond.wait_for(lambda: listener.last_stamp_ns > killed_ns, GIVE_UP_S):
                raise RuntimeError(f"nothing on ROS within {GIVE_UP_S:g} s of killing {target}")
    new = graph.supervisor.pid(target)
    if new is not None and new != pid:
        try:
            spawned = psutil.Process(new).create_time() * 1e3 - killed_ns / 1e6
        except psutil.NoSuchProcess:
            spawned = -1.0
        if spawned > 0:  # (a standby that took over was started long before)
            kill["spawned"] = round(spawned, 1)
    return kill


def phases(lines: list[tuple[int, str]], killed_ns: int) -> dict[str, float]:
    """[ms] after the kill of each phase mark among one service's `lines` (the first of each)."""
    out: dict[str, float] = {}
    for t, line in lines:
        if "exited with code" in line and "detected" not in out:
            out["detected"] = (t - killed_ns) / 1e6
        for phase, text in MARKS.items():
            texts = (text,) if isinstance(text, str) else text
            if phase not in out and any(x in line for x in texts):
                out[phase] = (t - killed_ns) / 1e6
    return out


def idle_cost(pid: int | None, seconds: float) -> dict[str, float]:
    """The idle standby's CPU over `seconds` [% of one core] and its memory [MB] (resident, and its own pages)."""
    process = psutil.Process(pid)
    before = sum(process.cpu_times()[:2])
    time.sleep(seconds)
    cpu = 100.0 * (sum(process.cpu_times()[:2]) - before) / seconds
    memory = process.memory_full_info()
    return {"cpu_percent": cpu, "rss_mb": memory.rss / 1e6, "uss_mb": memory.uss / 1e6}


def summary(values: list[float]) -> dict[str, float]:
    """p50, max and count of `values`, in their own unit."""
    stats = percentiles_us([v * 1e3 for v in values])  # (it takes ns and gives µs: so the unit stays)
    return {"p50": round(stats["p50"], 1), "max": round(stats["max"], 1), "n": len(values)}


def run(
    service: str = "mapper",
    repeats: int = 5,
    hand: str = "allegro",
    rate: float = 500.0,
    mode: str = "workspace",
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Kill the live `service` (mapper of `hand`, or ros2) `repeats` times; the gaps and their phases [ms]."""
    say = progress or (lambda _line: None)
    name = load_config(hand).name
    target = f"mapper-{name}" if service == "mapper" else "ros2"
    scratch = tempfile.TemporaryDirectory(prefix="handmap-bench-restart-")
    ros_env = {"ROS_DOMAIN_ID": str(1 + (os.getpid() + 25) % 100), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    settings = {
        "HANDMAP_SESSION": f"benchrestart{os.getpid()}",
        "HANDMAP_ROUTER_PORT": str(free_port()),
        "HANDMAP_RATE": str(rate),
        "HANDMAP_MODE": mode,
        "HANDMAP_OUT_DIR": scratch.name,
        "HANDMAP_ROS2_TF": "off",
        "HANDMAP_ROS2_PH_TOPIC": "none",
        **ros_env,
    }
    names = ["router", "source"] + (["ros2"] if service == "ros2" else [])
    listener = None
    if service == "ros2":
        from shared.apps.bench.ros2 import ListenerProcess  # (rclpy only where ROS is measured)

        capacity = round(rate * (START_S + repeats * (SETTLE_S + GIVE_UP_S)))
        listener = ListenerProcess(default_command_topic(name), capacity, {**os.environ, **ros_env})
        settings["HANDMAP_ROS2_WAIT_SUBSCRIBERS"] = str(START_S)
    lines = Lines()
    kills: list[dict] = []
    first = FirstAfter()
    try:
        with scratch, Graph(services=names, hands=[hand], settings=settings, output=lines) as graph:
            assert graph.session is not None and graph.alive is not None  # (open inside `with graph`)
            graph.session.declare_subscriber(graph.keys.command(name), first)
            with_standby = graph.supervisor.children[target].spec.standby
            idle: list[dict] = []
            first.arm(time.time_ns())
            if first.wait(round(SETTLE_S * rate / 2), GIVE_UP_S) is None:
                raise RuntimeError(f"no commands from {target} within {GIVE_UP_S:g} s of the start")
            for i in range(repeats):
                if with_standby:  # the steady state the launcher keeps: a standby idle beside the live process
                    if not graph.alive.wait(standby_name(target), GIVE_UP_S):
                        raise RuntimeError(f"no standby of {target} within {GIVE_UP_S:g} s")
                    idle.append(idle_cost(graph.supervisor.standby_pid(target), SETTLE_S))
                else:
                    time.sleep(SETTLE_S)
                kill = kill_once(graph, target, first, listener)
                kills.append(kill)
                gap = f", gap {kill['gap_ms']} ms" if "gap_ms" in kill else ""
                say(f"kill {i + 1}/{repeats}: {target} pid {kill['killed_pid']}{gap}")
            time.sleep(0.5)  # the last kill's lines
            for kill in kills:
                marks = phases(lines.since(kill["killed_ns"], target), kill["killed_ns"])
                kill.update({k: round(v, 1) for k, v in marks.items() if k not in kill})
    finally:
        if listener is not None:
            listener.stop()
    if listener is not None:
        received = sorted(listener.received, key=lambda pair: pair[1])
        for kill in kills:
            after = [r for s, r in received if s > kill["killed_ns"]]
            kill["gap_ms"] = round((min(after) - kill["killed_ns"]) / 1e6, 1) if after else None
    gaps = [k["gap_ms"] for k in kills if k.get("gap_ms") is not None]
    phase_names = ["detected", "spawned", "imported", "built", "ready", "taken_over"]
    return {
        "service": service,
        "target": target,
        "hand": name,
        "rate_hz": rate,
        "mode": mode,
        "repeats": repeats,
        "where": "ROS 2 subscriber callback" if listener is not None else "Zenoh",
        "gap_ms": summary(gaps),
        "phases_ms": {p: summary([k[p] for k in kills if p in k]) for p in phase_names if any(p in k for k in kills)},
        "kills": [{k: v for k, v in kill.items() if k != "killed_ns"} for kill in kills],
        "standby": None
        if not with_standby
        else {
            "cpu_percent": summary([x["cpu_percent"] for x in idle]),  # (of one core, while idle)
            "rss_mb": summary([x["rss_mb"] for x in idle]),
            "uss_mb": summary([x["uss_mb"] for x in idle]),  # its own pages (not shared with any process)
        },
        "load_avg": [round(x, 2) for x in os.getloadavg()],
        "exit_codes": graph.exit_codes,
    }
