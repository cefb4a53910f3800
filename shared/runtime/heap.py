"""Give freed heap memory back to the operating system, periodically, in the long-running observers.

The recorder and the metrics logger allocate in bursts (a backlog after a busy second, Rerun's and zstd's
buffers) and free it again, but glibc's allocator keeps freed pages mapped: their RSS ratchets up with every
burst (measured: 1–8 MB per 2 minutes of Rerun logging, varying run to run; `malloc_trim` brought it back below
the starting level). Trimming every few seconds keeps the resident size at what is in use. Command-path services
do not trim: a trim holds the allocator's lock for a moment, which would show as latency there.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import threading

TRIM_PERIOD_S = 5.0


def _malloc_trim():
    name = ctypes.util.find_library("c")
    if name is None:
        return None
    try:
        return ctypes.CDLL(name).malloc_trim  # glibc only (not musl, not macOS)
    except (OSError, AttributeError):
        return None


def start_trimming(stop: threading.Event, period_s: float = TRIM_PERIOD_S) -> bool:
    """Trim the heap every `period_s` until `stop` is set, on a daemon thread; False where there is no trim."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int

    def run() -> None:
        while not stop.wait(period_s):
            trim(0)

    threading.Thread(target=run, name="heap-trim", daemon=True).start()
    return True
