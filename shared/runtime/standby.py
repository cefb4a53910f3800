"""A service process started as the launcher's warm standby: everything a restart would spend its time on done
ahead (the interpreter, the imports, the model and the compiled kernels loaded, the Zenoh session open, the
subscriptions declared), nothing that a live service does (no output published, no status, not its liveliness
token) until the launcher hands it the service.

The launcher (shared/apps/launch/supervisor.py) starts it with `STANDBY_ENV` set and a pipe as its stdin, and
writes `TAKE_OVER` to that pipe when the live process dies. A pipe rather than a signal: a line written before
the standby got to its wait (a death during its start-up) waits in the pipe instead of killing a process whose
handler is not installed yet; and the pipe's end (the launcher gone) stops the standby.

While idle it holds the liveliness token `<service>.standby`, so that whoever needs to can tell it is there
(`standby_name`).
"""

from __future__ import annotations

import os
import sys
import threading
from collections.abc import Mapping
from typing import IO

STANDBY_ENV = "HANDMAP_STANDBY"
TAKE_OVER = "take over\n"  # (text: the launcher writes it to a text-mode pipe)
STANDBY_SUFFIX = ".standby"
STOP_POLL_S = 0.1  # [s] how often an idle standby looks whether it is asked to stop (a take-over wakes it at once)


def is_standby(environ: Mapping[str, str] = os.environ) -> bool:
    return environ.get(STANDBY_ENV) == "1"


def standby_name(service: str) -> str:
    """The liveliness name of `service`'s idle standby."""
    return service + STANDBY_SUFFIX


class Standby:
    """Waits for the launcher's `TAKE_OVER` line on `stream` (a thread reads it); its end sets `stop`."""

    def __init__(self, stop: threading.Event, stream: IO[bytes] | None = None):
        self.stop = stop
        self.taken = threading.Event()
        self._stream = stream if stream is not None else sys.stdin.buffer
        threading.Thread(target=self._read, name="standby", daemon=True).start()

    def _read(self) -> None:
        line = self._stream.readline()
        if line.decode(errors="replace") == TAKE_OVER:
            self.taken.set()
        else:  # the pipe's end: the launcher is gone (or wrote what it never writes)
            self.stop.set()

    def wait(self) -> bool:
        """Block until the service is handed over (True) or the process is to stop (False)."""
        while not self.taken.wait(STOP_POLL_S):
            if self.stop.is_set():
                return False
        return not self.stop.is_set()
