"""A stop signal must stop a process wherever its main thread is, also inside a wait on the stop event itself."""

from __future__ import annotations

import subprocess
import sys

from tests.support import ROOT

# The main thread holds the stop event's lock, as `Event.wait` does between its acquire and its sleep, when the
# SIGTERM arrives: a handler that set the event there would wait for that lock forever (the simulator's hang).
SIGNAL_INSIDE_THE_WAIT = """
import os, signal, threading
from shared.runtime.signals import stop_on_signals

stop = threading.Event()
stop_on_signals(stop, lambda sig: print("announced", sig.name, flush=True))
with stop._cond:
    os.kill(os.getpid(), signal.SIGTERM)
    for _ in range(100_000):  # bytecodes: the interpreter runs its Python-level handler here
        pass
print("set:", stop.wait(60), flush=True)
"""


def test_a_signal_inside_the_stop_events_wait_sets_it() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", SIGNAL_INSIDE_THE_WAIT], capture_output=True, text=True, timeout=120, cwd=ROOT
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split("\n")[:2] == ["announced SIGTERM", "set: True"], proc.stdout


def test_sigint_stops_too_and_no_keyboard_interrupt_is_raised() -> None:
    code = SIGNAL_INSIDE_THE_WAIT.replace("signal.SIGTERM", "signal.SIGINT")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "KeyboardInterrupt" not in proc.stderr
    assert proc.stdout.split("\n")[:2] == ["announced SIGINT", "set: True"], proc.stdout
