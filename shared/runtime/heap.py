"""Give freed heap memory back to the operating system, periodically, in the long-running observers.

The recorder and the metrics logger allocate in bursts (a backlog after a busy second, Rerun's and zstd's
buffers) and free it again, but glibc's allocator keeps freed pages mapped: their RSS ratchets up with every
burst (measured: 1–8 MB per 2 minutes of Rerun logging, varying run to run; `malloc_trim` brought it back below
the starting level). Trimming every few seconds keeps the resident size at what is in use. Command-path services
do not trim: a trim holds the allocator's lock for a moment, which would show as latency there.

Rerun's and pyarrow's native libraries bring their own allocator (mimalloc), which `malloc_trim` cannot reach and
which by default keeps freed pages resident: the metrics logger grew 1 MB per 2-3 minutes of a 1 kHz session that
way, more the larger its batches of views, until its heaps covered its largest bursts (~20 minutes).
`release_native_frees` makes mimalloc give pages back at once and pyarrow allocate from glibc's heap, which the trim
reaches (side by side, the metrics node fed a recorded session with its views to a file: 4.5 → 1.2 MB of growth over
the same 3.5 minutes of session, 16 MB less resident).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import threading

TRIM_PERIOD_S = 5.0
NATIVE_ALLOCATOR_ENV = {
    "MIMALLOC_PURGE_DELAY": "0",  # [ms] return freed pages now, not after a delay (and then only under pressure)
    "MIMALLOC_PURGE_DECOMMITS": "1",  # decommit them (RSS drops) rather than mark them reusable
    "ARROW_DEFAULT_MEMORY_POOL": "system",  # pyarrow's arrays on glibc's heap, which `malloc_trim` returns
}


def release_native_frees() -> None:
    """Native allocators' settings for a long-running observer; must run before rerun or pyarrow is imported (they
    read them when their library loads). A value already in the environment is kept."""
    for name, value in NATIVE_ALLOCATOR_ENV.items():
        os.environ.setdefault(name, value)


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
