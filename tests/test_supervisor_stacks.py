"""A service that does not stop on SIGTERM leaves its threads' Python stacks in the log before its SIGKILL: the
only trace of where it hung (the graph's stop otherwise records just an exit code of -9)."""

from __future__ import annotations

import sys
import threading

from shared.apps.launch.compose import ServiceSpec
from shared.apps.launch.supervisor import Supervisor

# A service (service_main's options, logging and signal set-up) whose main thread ignores SIGTERM and is held in a
# call that no Python signal handler interrupts for good: sleep resumes after each signal.
HUNG_SERVICE = """
import signal, sys, time, types
from shared.runtime.entry import service_main

def held_in_a_library_call():
    while True:
        time.sleep(3600)

def run(args):
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    print("up", flush=True)
    held_in_a_library_call()

module = types.ModuleType("hung")
module.NAME, module.add_arguments, module.run = "hung", lambda parser: None, run
sys.exit(service_main(module, []))
"""


class HungSpec(ServiceSpec):
    def command(self) -> list[str]:
        return [sys.executable, "-c", HUNG_SERVICE]


def test_a_service_hung_at_stop_logs_its_stacks_before_the_kill() -> None:
    lines: list[str] = []
    up = threading.Event()

    def output(name: str, line: str) -> None:
        lines.append(line)
        if line == "up":
            up.set()

    supervisor = Supervisor([HungSpec("hung", ["hung"], {})], output=output)
    supervisor.start()
    try:
        assert up.wait(60), lines
    finally:
        codes = supervisor.stop(timeout=0.5)
    assert codes == {"hung": -9}
    text = "\n".join(lines)
    assert "its threads' stacks follow" in text
    assert "held_in_a_library_call" in text, text  # the main thread's frame, from the dump
    assert text.index("held_in_a_library_call") < text.index("did not stop on SIGTERM; killed")
