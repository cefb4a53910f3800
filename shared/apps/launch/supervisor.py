"""Starting, watching and stopping the graph's processes: log prefixes, restart policies, clean shutdown.

Dependencies are waited for by their liveliness tokens (the router: by its TCP port accepting connections), so
`start` returns when every service has announced itself, not after a guessed delay.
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

log = logging.getLogger("handmap.launch")
# Restarts closer together than this count as a crash loop and back off (at most CRASH_BACKOFF_S).
CRASH_WINDOW_S = 10.0
CRASH_LOOP_RESTARTS = 5
CRASH_BACKOFF_S = 2.0
STARTUP_POLL_S = 0.1  # [s] how often a start-up wait looks whether the child has exited
STACKS_WAIT_S = 1.0  # [s] a hung child's stack dump gets this long to reach the log before its SIGKILL
LAST_LINES = 8  # a service's last output lines, shown when it fails to start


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

    def _spawn(self, child: Child) -> None:
        proc = subprocess.Popen(
            child.spec.command(),
            env=child.env,
            cwd=self.cwd,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            start_new_session=True,  # Ctrl-C reaches the launcher only; it stops the children in order
            preexec_fn=_die_with_parent if sys.platform == "linux" else None,
        )
        child.process = proc
        threading.Thread(target=self._pump, args=(child.spec.name, proc), daemon=True).start()

    def _pump(self, name: str, proc: subprocess.Popen) -> None:
        child = self.children[name]
        assert proc.stdout is not None  # (started with stdout=PIPE)
        for line in proc.stdout:
            line = line.rstrip("\n")
            if child.stopping and SHUTDOWN_NOISE in line:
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
        while not self._stopping.wait(0.02):
            for child in self.children.values():
                proc = child.process
                if proc is None or child.stopping or not child.up:  # (start-up failures: `_wait_up` reports them)
                    continue
                code = proc.poll()
                if code is None:
                    continue
                child.exit_codes.append(code)
                if self._should_restart(child, code):
                    self._restart(child, code)
                else:
                    self.output(child.spec.name, f"exited with code {code}; restart policy {child.spec.restart}")
                    child.process = None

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
        self.output(child.spec.name, f"exited with code {code}; restarting (policy {child.spec.restart})")
        self.restart_log.append((child.spec.name, now, code))
        if delay and self._stopping.wait(delay):
            return
        child.restarts += 1
        with self._lock:
            if not self._stopping.is_set():
                self._spawn(child)

    def stop(self, timeout: float = 10.0) -> dict[str, int | None]:
        """SIGTERM the children in tiers, dependents first, each tier once the one before has exited; SIGKILL what
        is still running `timeout` after its SIGTERM. Exit codes."""
        self._stopping.set()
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

    def running(self) -> dict[str, bool]:
        return {n: c.process is not None and c.process.poll() is None for n, c in self.children.items()}
