"""What the tests of real processes share: free ports and graph settings, the CLI as a subprocess, inboxes of
decoded messages and of log lines, a service process with its output, and the graph the test plays the glove in.

Every wait here is on a message, a log line, a liveliness token or a process's exit; its timeout only says when
to give up (`GIVE_UP_S`, generous: a loaded machine is slow, never wrong).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from collections import deque
from collections.abc import Callable
from pathlib import Path

from shared.apps.launch.supervisor import free_port
from shared.wire.messages import decode

__all__ = ["GIVE_UP_S", "Inbox", "Lines", "Proc", "free_port", "graph_settings", "handmap"]

GIVE_UP_S = 90.0  # [s] how long a wait for something that must happen goes on before the test fails
ROOT = Path(__file__).resolve().parents[1]


def graph_settings(name: str, **settings: str) -> dict[str, str]:
    """The environment of a test's own graph: a session name and a router port of its own (so that tests running
    side by side never meet), plus `settings` (HANDMAP_* variables)."""
    return {"HANDMAP_SESSION": f"{name}{os.getpid()}", "HANDMAP_ROUTER_PORT": str(free_port()), **settings}


def handmap(*args: str, timeout: float = 300, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """The `handmap` CLI in a subprocess (this interpreter), output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "shared.apps.cli.main", *args], capture_output=True, text=True, timeout=timeout, env=env
    )


class Inbox:
    """Decoded messages of one key, and a way to wait for one that satisfies a predicate."""

    def __init__(self, kind, maxlen: int = 5000):
        self.kind = kind
        self.items: deque = deque(maxlen=maxlen)
        self.cond = threading.Condition()

    def __call__(self, sample) -> None:
        msg = decode(sample.payload.to_bytes(), self.kind)
        with self.cond:
            self.items.append(msg)
            self.cond.notify_all()

    def wait_for(self, predicate, timeout: float = GIVE_UP_S):
        found = []

        def check() -> bool:
            found[:] = [m for m in self.items if predicate(m)]
            return bool(found)

        with self.cond:
            self.cond.wait_for(check, timeout)
        return found[0] if found else None

    def wait_count(self, n: int, predicate=lambda m: True, timeout: float = GIVE_UP_S) -> list:
        """The messages that satisfy `predicate` once there are at least `n` of them (fewer if it gave up)."""
        found = []

        def check() -> bool:
            found[:] = [m for m in self.items if predicate(m)]
            return len(found) >= n

        with self.cond:
            self.cond.wait_for(check, timeout)
        return list(found)

    def snapshot(self) -> list:
        with self.cond:
            return list(self.items)


class Lines:
    """Log lines of a graph's services ("name| line"), usable as a Graph's `output`, with a wait for a line."""

    def __init__(self):
        self.lines: list[str] = []
        self.cond = threading.Condition()

    def __call__(self, name: str, line: str) -> None:
        with self.cond:
            self.lines.append(f"{name}| {line}")
            self.cond.notify_all()

    def __len__(self) -> int:
        with self.cond:
            return len(self.lines)

    def __bool__(self) -> bool:  # (an empty inbox is still an output: `output or default` must keep it)
        return True

    def __getitem__(self, index):
        with self.cond:
            return self.lines[index]

    def __iter__(self):
        return iter(self[:])

    def wait_for(self, text: str, since: int = 0, timeout: float = GIVE_UP_S) -> bool:
        """Whether a line containing `text` came at or after position `since`."""
        with self.cond:
            return self.cond.wait_for(lambda: any(text in line for line in self.lines[since:]), timeout)

    def tail(self, n: int = 20) -> str:
        return "\n".join(self[-n:])


class Proc:
    """A service process (`python -m <argv>`); its merged output is collected, and `ready` is set by its "ready"
    log line (every service logs one once its session is open and it serves)."""

    def __init__(self, name: str, argv: list[str], env: dict[str, str] | None = None, **popen):
        self.name = name
        self.lines: list[str] = []
        self.ready = threading.Event()
        self.popen = subprocess.Popen(
            [sys.executable, "-m", *argv],
            env=env,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            **popen,
        )
        self._reader = threading.Thread(target=self._read, name=f"out-{name}", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.popen.stdout:
            self.lines.append(line.rstrip("\n"))
            if line.rstrip().endswith(": ready"):
                self.ready.set()
        self.ready.set()  # it exited: wake a waiter, which then sees the exit

    def wait_ready(self, timeout: float = GIVE_UP_S) -> None:
        import pytest

        if not self.ready.wait(timeout) or self.popen.poll() is not None:
            state = f"exited with {self.popen.returncode}" if self.popen.returncode is not None else "silent"
            pytest.fail(f"{self.name} did not get ready ({state}):\n" + "\n".join(self.lines[-20:]))

    def wait(self, timeout: float = GIVE_UP_S) -> int:
        """Its exit code once it has exited by itself, its output read to the end."""
        code = self.popen.wait(timeout)
        self._reader.join(timeout)
        return code

    def stop(self) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
        try:
            code = self.popen.wait(30)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            code = self.popen.wait()
        self._reader.join(5)
        return code


def until(predicate: Callable[[], bool], step: Callable[[], None], timeout: float = GIVE_UP_S) -> bool:
    """Repeat `step` until `predicate` holds (True) or the time to give up has come (False): for a condition
    that only a repeated stimulus brings about (a peer that reconnects by itself, say)."""
    import time

    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        step()
    return True


def glove_frame(g, q=None):
    """A PH frame for the glove graph (conftest's `glove_graph`): the open hand, or `q`."""
    from shared.models.human.motions import open_pose
    from shared.wire.messages import HandJoints

    return HandJoints(hand="paradigmatic", positions=(open_pose(g.primary) if q is None else q).tolist())


def glove_publish(g, message) -> int:
    """Publish a frame as the glove; return its stamp [ns]."""
    g.glove.put(message)
    return message.header.stamp_ns


def glove_send_good(g) -> int:
    """Publish one good frame; return its stamp once its (fresh) command has arrived."""
    stamp = glove_publish(g, glove_frame(g))
    got = g.commands.wait_for(lambda c: c.lineage.source_stamp_ns == stamp and not c.stale)
    assert got is not None, "a good frame was not mapped:\n" + g.lines.tail()
    return stamp


class JsonLinesProcess:
    """A helper script of the tests (a ROS 2 listener, a robot stand-in) in a subprocess: the JSON objects it prints
    a line each, collected as they come, with waits on them."""

    def __init__(self, script: str, args: list[str], env: dict[str, str]):
        self.lines: list[dict] = []
        self.cond = threading.Condition()
        self.popen = subprocess.Popen(
            [sys.executable, str(ROOT / "tests" / script), *args],
            env=env,
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.popen.stdout is not None  # (started with stdout=PIPE)
        for line in self.popen.stdout:
            with self.cond:
                self.lines.append(json.loads(line))
                self.cond.notify_all()

    def messages(self, topic: str) -> list[dict]:
        with self.cond:
            return [m for m in self.lines if m.get("topic") == topic]

    def wait_count(self, topic: str, n: int) -> list[dict]:
        with self.cond:
            self.cond.wait_for(lambda: sum(m.get("topic") == topic for m in self.lines) >= n, GIVE_UP_S)
        return self.messages(topic)

    def terminate(self) -> int:
        """SIGTERM, then its exit code once it is gone."""
        self.popen.terminate()
        code = self.popen.wait(30)
        self._reader.join(5)
        return code


def wait_replaced(graph, service: str, since: int, timeout: float = GIVE_UP_S) -> bool:
    """Whether the launcher replaced `service` after line `since` of `graph.lines` (a SIGKILL's aftermath): its
    warm standby took over (the launcher's line says so, milliseconds after the death: too fast for a watch of
    the token's absence), or a cold start's new process declared the token again once the old one's had gone."""
    lines = graph.lines
    if not lines.wait_for(f"{service}| exited with code", since, timeout):
        return False
    prefix = f"{service}| "
    if any(line.startswith(prefix) and "standby" in line and "took over" in line for line in lines[since:]):
        return True
    return graph.alive.wait(service, timeout, present=False) and graph.alive.wait(service, timeout)
