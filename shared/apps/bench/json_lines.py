"""A benchmark's helper process that reports on standard output, a JSON object a line: read on a thread of its
own so that the child never blocks on a full pipe while the benchmark paces its publishing."""

from __future__ import annotations

import json
import subprocess
import sys
import threading

STOP_WAIT_S = 30.0  # [s] at most for the child to exit after SIGTERM (it writes its final report first)


class JsonLinesChild:
    """`python -m MODULE ARGS...` as a child; each line it prints goes to `on_item`, `{"matched": ...}` sets
    `matched` (the child has discovered what it listens to). Subclasses keep what they need of the rest."""

    def __init__(self, module: str, args: list[str], env: dict[str, str] | None = None):
        self.matched = threading.Event()
        self.cond = threading.Condition()
        self.popen = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def on_item(self, item: dict) -> None:
        """One report line of the child's other than `matched`, on the reader thread."""
        raise NotImplementedError

    def _read(self) -> None:
        assert self.popen.stdout is not None  # (started with stdout=PIPE)
        for line in self.popen.stdout:
            item = json.loads(line)
            if "matched" in item:
                self.matched.set()
            else:
                self.on_item(item)

    def stop(self) -> None:
        """SIGTERM, then the child's last lines read to the end (its final report)."""
        self.popen.terminate()
        try:
            self.popen.wait(STOP_WAIT_S)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
        self._thread.join(STOP_WAIT_S)
