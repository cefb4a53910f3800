"""Starting, watching and stopping the graph's processes: log prefixes, restart policies, clean shutdown.

Dependencies are waited for by their liveliness tokens (the router: by its TCP port accepting connections), so
`start` returns when every service has announced itself, not after a guessed delay.

A child's death is noticed at once: a thread per process blocks in its `wait` (waitpid) and wakes the watcher,
which restarts it. A service whose spec asks for it (`ServiceSpec.standby`) has a warm standby besides: a second
process, started `STANDBY_DELAY_S` after the live one came up, that sits imported and loaded but idle
(shared/runtime/standby.py) until the launcher writes `TAKE_OVER` to its stdin when the live one dies; a new
standby follows. Where the standby is gone or not wanted, a death is a cold restart, as before.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from shared.apps.launch.compose import ServiceSpec
from shared.core.errors import HandmapError
from shared.runtime.entry import STACKS_SIGNAL
from shared.runtime.standby import STANDBY_ENV, TAKE_OVER

log = logging.getLogger("handmap.launch")
# Restarts closer together than this count as a crash loop and back off (at most CRASH_BACKOFF_S).
CRASH_WINDOW_S = 10.0
CRASH_LOOP_RESTARTS = 5
CRASH_BACKOFF_S = 2.0
STARTUP_POLL_S = 0.1  # [s] how often a start-up wait looks whether the child has exited
STACKS_WAIT_S = 1.0  # [s] a hung child's stack dump gets this long to reach the log before its SIGKILL
LAST_LINES = 8  # a service's last output lines, shown when it fails to start
# [s] a standby starts this long after its service came up or took over: its start-up (a second or more of CPU)
# never competes with the process that has just begun to serve.
STANDBY_DELAY_S = 2.0


@dataclass
class Child:
    spec: ServiceSpec
    env: dict[str, str]
    process: subprocess.Popen | None = None
    restarts: int = 0
    recent: list[float] = field(default_factory=list)
    exit_codes: list[int] = field(default_factory=list)
    stopping: bool = False
    up: bool = False  # came up once: from then on, an exit is a crash for the restart policy
    last_lines: deque[str] = field(default_factory=lambda: deque(maxlen=LAST_LINES))
    standby: subprocess.Popen | None = None  # the warm standby (`spec.standby`), started and idle
    standby_due: float | None = None  # [s, time.monotonic()] when the next standby is to start
    takeovers: int = 0  # restarts that a standby took


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM when the launcher dies, so no service outlives it (Linux). The signal
    follows the thread that spawned the child, not the process: see `Supervisor._watch`."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def router_endpoint(env: Mapping[str, str]) -> tuple[str, int] | None:
    for endpoint in (env.get("HANDMAP_LISTEN") or "").split(","):
        proto, _, rest = endpoint.strip().partition("/")
        host, _, port = rest.rpartition(":")
        if proto == "tcp" and port.isdigit() and int(port) > 0:
            return host, int(port)
    return None


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port nobody listens on at the moment, for a router of one's own (tests, benchmarks, `handmap run`)."""
    with socket.socket() as sock:
        sock.bind((host, 0))
        return sock.getsockname()[1]


def wait_port(host: str, port: int, timeout: float, process: subprocess.Popen | None = None) -> bool:
    """True once host:port accepts connections; False after `timeout`, or at once if `process` has exited."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if process is not None and process.poll() is not None:
            return False
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            time.sleep(0.02)
    return False


# Zenoh logs this error when data for a key expression arrives after its declaration went, as happens to every
# subscriber while the graph stops: nothing is wrong, and nothing is lost that the service still needed.
SHUTDOWN_NOISE = "Received Data for unknown key_expr"
_print_lock = threading.Lock()


def _print_line(name: str, line: str) -> None:
    """One service's line, written whole: lines of services printing at the same moment never merge."""
    with _print_lock:
        sys.stdout.write(f"{name:<18}| {line}\n")
        sys.stdout.flush()


class Supervisor:
    """Runs `specs` (in dependency order) as child processes of this one."""

    def __init__(
        self,
        specs: list[ServiceSpec],
        base_env: Mapping[str, str] | None = None,
        cwd: Path | None = None,
        output: Callable[[str, str], None] | None = None,
    ):
        self.cwd = cwd
        self.output = output or _print_line
        base = dict(os.environ if base_env is None else base_env)
        base.setdefault("PYTHONUNBUFFERED", "1")
        base.setdefault("NO_COLOR", "1")  # Zenoh's log lines come through a pipe: no ANSI colour codes
        self.children = {s.name: Child(s, {**base, **s.environment, "HANDMAP_SERVICE_NAME": s.name}) for s in specs}
        self._lock = threading.Lock()
        self._stopping = threading.Event()
        self._watch_ended = threading.Event()  # the watcher polls and restarts no more
        self._stopped = threading.Event()  # every child has exited: the watcher thread may end
        self._watcher: threading.Thread | None = None
        self._wake = threading.Event()  # a child exited (or the stop began): the watcher looks at once
        self.restart_log: list[tuple[str, float, int]] = []  # (service, time.monotonic(), exit code)

    # --- lifecycle -----------------------------------------------------------------------------------------

    def start(self, alive: Callable[[str, float], bool] | None = None, timeout: float = 60.0) -> None:
        """Start every child after its dependencies are up; `alive(name, timeout)` waits for a liveliness token."""
        for child in self.children.values():
            for dep in child.spec.depends_on:
                self._wait_up(self.children[dep], alive, timeout)
            self._spawn(child)
        for child in self.children.values():
            self._wait_up(child, alive, timeout)
            if child.spec.standby:
                child.standby_due = time.monotonic() + STANDBY_DELAY_S
        self._watcher = threading.Thread(target=self._watch, name="supervisor", daemon=True)
        self._watcher.start()

    def _wait_up(self, child: Child, alive: Callable[[str, float], bool] | None, timeout: float) -> None:
        """Until `child` is up (its router port accepts connections, or its liveliness token is there); a child
        that exits meanwhile fails the start at once: what failed before it was ever up (a port in use, a bad
        option) fails again on a restart."""
        endpoint = router_endpoint(child.env) if child.spec.argv[:1] == ["router"] else None
        deadline = time.monotonic() + timeout
        ok = False
        while not ok and time.monotonic() < deadline:
            if child.process is not None and child.process.poll() is not None:
                break
            step = min(STARTUP_POLL_S, max(0.0, deadline - time.monotonic()))
            if endpoint is not None:
                host = endpoint[0] if endpoint[0] not in ("0.0.0.0", "") else "127.0.0.1"
                ok = wait_port(host, endpoint[1], step, child.process)
            elif alive is not None:
                ok = alive(child.spec.name, step)
            else:
                return
        if not ok:
            code = child.process.poll() if child.process else None
            if code is not None:
                last = "\n".join(f"  {line}" for line in child.last_lines) or "  (no output)"
                raise HandmapError(f"service {child.spec.name} exited with code {code} while starting:\n{last}")
            raise HandmapError(f"service {child.spec.name} did not come up within {timeout:.0f} s (running, silent)")
        child.up = True

    def _spawn(self, child: Child, standby: bool = False) -> None:
        """Start the child's process, or its standby (told so by its environment; its stdin a pipe that the
        launcher writes `TAKE_OVER` to, and whose end, the launcher's death, stops it)."""
        proc = subprocess.Popen(
            child.spec.command(),
            env={**child.env, STANDBY_ENV: "1"} if standby else child.env,
            cwd=self.cwd,
            stdin=subprocess.PIPE if standby else subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the children in order
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        if standby:
            child.standby = proc
        else:
            child.process = proc
        threading.Thread(target=self._pump, args=(child, proc), daemon=True).start()
        threading.Thread(target=self._await_exit, args=(proc,), daemon=True).start()

    def _await_exit(self, proc: subprocess.Popen) -> None:
        """Block in the process's waitpid; wake the watcher the moment it exits (no polling delay)."""
        proc.wait()
        self._wake.set()

    def _pump(self, child: Child, proc: subprocess.Popen) -> None:
        name = child.spec.name
        assert proc.stdout is not None  # (started with stdout=PIPE)
        for line in proc.stdout:
            line = line.rstrip("\n")
            if child.stopping and SHUTDOWN_NOISE in line:
                continue
            if proc is child.standby:  # (a standby that took over is the child's process: its lines are the child's)
                self.output(f"{name} (standby)", line)
                continue
            child.last_lines.append(line)
            self.output(name, line)

    def _watch(self) -> None:
        try:
            self._poll_and_restart()
        finally:
            self._watch_ended.set()
        # A child restarted from here has this thread as its parent: its PR_SET_PDEATHSIG fires when this thread
        # ends. So the thread lives until every child has exited, and `stop` keeps its order for those too.
        self._stopped.wait()

    def _poll_and_restart(self) -> None:
        while not self._stopping.is_set():
            self._wake.wait(self._next_due())
            self._wake.clear()  # (before the look: an exit from now on wakes the next wait)
            if self._stopping.is_set():
                return
            for child in self.children.values():
                if child.stopping or not child.up:  # (start-up failures: `_wait_up` reports them)
                    continue
                self._look_at(child)

    def _next_due(self) -> float | None:
        """[s] until the next standby is due to start (None: nothing is due, only an exit wakes the watcher)."""
        due = [c.standby_due for c in self.children.values() if c.standby_due is not None]
        return None if not due else max(0.0, min(due) - time.monotonic())

    def _look_at(self, child: Child) -> None:
        standby = child.standby
        if standby is not None and standby.poll() is not None:
            self.output(child.spec.name, f"its standby exited with code {standby.returncode}; another follows")
            child.standby, child.standby_due = None, time.monotonic() + STANDBY_DELAY_S
        proc = child.process
        if proc is not None and (code := proc.poll()) is not None:
            child.exit_codes.append(code)
            if self._should_restart(child, code):
                self._restart(child, code)
            else:
                self.output(child.spec.name, f"exited with code {code}; restart policy {child.spec.restart}")
                child.process = None
        due = child.standby_due
        if due is not None and time.monotonic() >= due and child.process is not None and child.standby is None:
            child.standby_due = None
            with self._lock:
                if not self._stopping.is_set():
                    self._spawn(child, standby=True)

    def _should_restart(self, child: Child, code: int) -> bool:
        policy = child.spec.restart
        if policy in ("always", "unless-stopped"):
            return True
        if policy == "on-failure" and code != 0:
            return child.spec.max_restarts is None or child.restarts < child.spec.max_restarts
        return False

    def _restart(self, child: Child, code: int) -> None:
        now = time.monotonic()
        child.recent = [t for t in child.recent if now - t < CRASH_WINDOW_S] + [now]
        delay = 0.0 if len(child.recent) <= CRASH_LOOP_RESTARTS else CRASH_BACKOFF_S
        self.restart_log.append((child.spec.name, now, code))
        if self._take_over(child, code, delay):
            return
        self.output(child.spec.name, f"exited with code {code}; restarting (policy {child.spec.restart})")
        if delay and self._stopping.wait(delay):
            return
        child.restarts += 1
        with self._lock:
            if not self._stopping.is_set():
                self._spawn(child)

    def _take_over(self, child: Child, code: int, delay: float) -> bool:
        """Hand the dead process's place to the child's standby, if it has one that is running: True if it did.
        The next standby starts `STANDBY_DELAY_S` later (a crash loop's backoff later still)."""
        standby = child.standby
        if standby is None or standby.poll() is not None or standby.stdin is None:
            return False
        child.process, child.standby = standby, None  # (first: its lines from now on are the service's)
        try:
            standby.stdin.write(TAKE_OVER)
            standby.stdin.flush()
        except OSError:  # it died this very moment: a cold restart
            return False
        child.standby_due = time.monotonic() + STANDBY_DELAY_S + delay
        child.restarts += 1
        child.takeovers += 1
        self.output(
            child.spec.name,
            f"exited with code {code}; its standby (pid {standby.pid}) took over (policy {child.spec.restart})",
        )
        return True

    def stop(self, timeout: float = 10.0) -> dict[str, int | None]:
        """SIGTERM the children in tiers, dependents first, each tier once the one before has exited; SIGKILL what
        is still running `timeout` after its SIGTERM. Exit codes."""
        self._stopping.set()
        self._wake.set()
        if self._watcher is not None:
            self._watch_ended.wait()  # its round finishes first, a restart in progress included
        try:
            return self._stop_children(timeout)
        finally:
            self._stopped.set()
            if self._watcher is not None:
                self._watcher.join()

    def _stop_children(self, timeout: float) -> dict[str, int | None]:
        # A service's Zenoh teardown (undeclarations, the session's close) talks to the router; with the router
        # stopping at the same moment it can hang until the SIGKILL (seen at 1 kHz: a source and a recorder exited
        # -9 at the graph's stop). So what others depend on goes only after they have gone.
        codes: dict[str, int | None] = {}
        remaining = list(self.children.values())
        with self._lock:
            for child in remaining:
                child.stopping = True
            self._stop_standbys(timeout)
            while remaining:
                needed = {dep for child in remaining for dep in child.spec.depends_on}
                tier = [c for c in remaining if c.spec.name not in needed] or remaining  # (compose refuses cycles)
                for child in tier[::-1]:
                    if child.process is not None and child.process.poll() is None:
                        child.process.send_signal(signal.SIGTERM)
                deadline = time.monotonic() + timeout
                for child in tier[::-1]:
                    codes[child.spec.name] = self._wait_or_kill(child, deadline)
                remaining = [c for c in remaining if c not in tier]
        return {name: codes[name] for name in reversed(self.children)}

    def _stop_standbys(self, timeout: float) -> None:
        """The idle standbys go first: they serve nothing, and their exit codes are not the services'."""
        standbys = [c.standby for c in self.children.values() if c.standby is not None]
        for proc in standbys:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in standbys:
            try:
                proc.wait(timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()

    def _wait_or_kill(self, child: Child, deadline: float) -> int | None:
        proc = child.process
        if proc is None:
            return child.exit_codes[-1] if child.exit_codes else None
        try:
            return proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            self.output(child.spec.name, "did not stop on SIGTERM; its threads' stacks follow, then SIGKILL")
            proc.send_signal(STACKS_SIGNAL)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(STACKS_WAIT_S)  # while its stderr is pumped into the log
            proc.kill()
            self.output(child.spec.name, "did not stop on SIGTERM; killed")
            return proc.wait()

    def pid(self, name: str) -> int | None:
        proc = self.children[name].process
        return proc.pid if proc is not None else None

    def standby_pid(self, name: str) -> int | None:
        """The pid of the service's standby, while it has one."""
        proc = self.children[name].standby
        return proc.pid if proc is not None and proc.poll() is None else None

    def running(self) -> dict[str, bool]:
        return {n: c.process is not None and c.process.poll() is None for n, c in self.children.items()}
