"""Keep the CPUs out of deep idle states while a command-path service runs (Linux PM QoS).

Between two frames a service sleeps; a CPU left idle halts, and on waking runs the next frame's work up to three
times slower (measured on this project's 2-core VM: the mapper's compute p50 57 µs back to back, 198 µs with a
0.8 ms sleep between frames, 74 µs with the request held; the two-hop Zenoh floor p50 339 → 104 µs). Writing a
latency bound to /dev/cpu_dma_latency asks the kernel to use only idle states that wake within the bound (0: poll)
for as long as the file stays open — the request ends with the process, however it ends. This is what real-time
tunings (tuned's latency-performance profile, cyclictest) do. It costs power: the CPUs poll instead of halting.
The device is root-only on most systems: without permission the service runs as before and says so in its log.
"""

from __future__ import annotations

import contextlib
import os
import struct
from collections.abc import Iterator

DEVICE = "/dev/cpu_dma_latency"
DEFAULT_US = 0  # [µs] the command-path services' default bound: poll rather than halt
_held: list[int] = []  # the open requests: closing one would withdraw it


def hold_cpu_latency(max_us: int) -> str:
    """Request a CPU wakeup latency of at most `max_us` µs (negative: none) for this process's lifetime; a
    description for the log."""
    fd, description = _request(max_us)
    if fd is not None:
        _held.append(fd)
    return description


@contextlib.contextmanager
def cpu_latency(max_us: int) -> Iterator[str]:
    """The same request for the duration of a `with` block (negative `max_us`: none); yields the description."""
    fd, description = _request(max_us)
    try:
        yield description
    finally:
        if fd is not None:
            os.close(fd)


def _request(max_us: int) -> tuple[int | None, str]:
    if max_us < 0:
        return None, "not requested"
    try:
        fd = os.open(DEVICE, os.O_WRONLY)
    except FileNotFoundError:
        return None, f"not requested: no {DEVICE} on this system"
    except PermissionError:
        return None, f"not requested: {DEVICE} is not writable by this user (root, or a udev rule granting write)"
    except OSError as exc:
        return None, f"not requested: {DEVICE}: {exc.strerror}"
    os.write(fd, struct.pack("i", max_us))
    return fd, f"held at {max_us} us"
