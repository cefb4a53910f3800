"""What every handmap process does before and around its main function: single-threaded BLAS, logging, and
turning a `HandmapError` into a message and exit code 2.

Imported first by the CLI and by each `python -m services.<name>`: the BLAS variables must be set before numpy
loads. The matrices here are tiny, and BLAS worker threads that spin-wait steal the cores the other services of
the graph need (measured: mapper compute ×3 under the graph's load).
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import os
import signal
import sys
from collections.abc import Callable
from types import ModuleType

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from shared.core.errors import HandmapError  # noqa: E402

STACKS_SIGNAL = signal.SIGUSR1
LOG_FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"


def guarded(call: Callable[[], int | None], verbose: bool = False) -> int:
    """Run `call` with logging set up; a `HandmapError` is printed as one line (exit 2), Ctrl-C is exit 130."""
    logging.basicConfig(level=logging.DEBUG if verbose else logging.INFO, format=LOG_FORMAT)
    try:
        return int(call() or 0)
    except HandmapError as exc:
        print(f"handmap: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


def service_main(module: ModuleType, argv: list[str] | None = None) -> int:
    """`python -m services.<name>` (and `handmap <name>`, which runs it): the service's own options, then `run`."""
    parser = argparse.ArgumentParser(prog=f"handmap {module.NAME}", description=module.__doc__)
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    module.add_arguments(parser)
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    # A service that does not stop on SIGTERM gets SIGUSR1 from the launcher before its SIGKILL: the Python stack
    # of every thread then goes to stderr (the graph's services.log), dumped from the signal itself, so also
    # while the main thread is held inside a library call where no Python signal handler can run.
    faulthandler.register(STACKS_SIGNAL, all_threads=True)
    code = guarded(lambda: module.run(args), args.verbose)
    # What the service had to finish is finished (its files and its session closed). The interpreter's teardown
    # would only run the libraries' exit handlers (Rerun's, Zenoh's) once more: seconds on a loaded machine, which
    # can outlast the launcher's grace period after SIGTERM.
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
