"""SIGTERM and SIGINT as a `threading.Event`, set on a thread of its own, never inside a signal handler.

Python runs a signal handler in the main thread between two bytecodes, wherever that thread is. Setting an Event
there deadlocks when the main thread was interrupted inside that same Event's `wait`, which holds the Event's lock
around its bookkeeping: `set` then waits for a lock its own thread holds, forever. A fixed-rate loop waits on its
stop event a thousand times a second, so that moment comes round (measured: about 1 signal in 4000 in a tight
wait loop; 1 graph stop in ~40 ended with the simulator SIGKILLed, its stack showing `on_signal → Event.set`
inside `Event.wait`).

So the signal only wakes a watcher thread (`signal.set_wakeup_fd`: the interpreter's C-level handler writes the
signal's number to a socket, from whichever thread the kernel chose), and the watcher sets the event. The
Python-level handler does nothing; it only replaces the default action (termination, KeyboardInterrupt).
"""

from __future__ import annotations

import signal
import socket
import threading
from collections.abc import Callable

STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
_sockets: list[socket.socket] = []  # the wakeup socket pair: as long as the process


def _ignore(_signum: int, _frame: object) -> None:
    """The Python-level handler: the watcher thread does the work (see the module's docstring)."""


def stop_on_signals(stop: threading.Event, announce: Callable[[signal.Signals], object] | None = None) -> None:
    """From now on SIGTERM and SIGINT set `stop` (after `announce(signal)`, e.g. a log line, on the watcher thread).
    Call it once, from the main thread (the wakeup socket is the process's one)."""
    reader, writer = socket.socketpair()
    writer.setblocking(False)  # the C-level handler must never block
    signal.set_wakeup_fd(writer.fileno(), warn_on_full_buffer=False)
    for sig in STOP_SIGNALS:
        signal.signal(sig, _ignore)

    def watch() -> None:
        while chunk := reader.recv(64):
            for number in chunk:
                if number in STOP_SIGNALS:
                    if announce is not None:
                        announce(signal.Signals(number))
                    stop.set()

    _sockets.extend((reader, writer))
    threading.Thread(target=watch, name="signals", daemon=True).start()
