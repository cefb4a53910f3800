"""What the tests of real processes share: free ports and graph settings, the CLI as a subprocess, and inboxes of
decoded messages."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from collections import deque

from shared.launch.supervisor import free_port
from shared.messages import decode

__all__ = ["Inbox", "free_port", "graph_settings", "handmap"]


def graph_settings(name: str, **settings: str) -> dict[str, str]:
    """The environment of a test's own graph: a session name and a router port of its own (so that tests running
    side by side never meet), plus `settings` (HANDMAP_* variables)."""
    return {"HANDMAP_SESSION": f"{name}{os.getpid()}", "HANDMAP_ROUTER_PORT": str(free_port()), **settings}


def handmap(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """The `handmap` CLI in a subprocess (this interpreter), output captured as text."""
    return subprocess.run(
        [sys.executable, "-m", "shared.cli.main", *args], capture_output=True, text=True, timeout=timeout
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

    def wait_for(self, predicate, timeout: float):
        found = []

        def check() -> bool:
            found[:] = [m for m in self.items if predicate(m)]
            return bool(found)

        with self.cond:
            self.cond.wait_for(check, timeout)
        return found[0] if found else None

    def snapshot(self) -> list:
        with self.cond:
            return list(self.items)
