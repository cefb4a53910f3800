"""Silencing what C++ libraries (urdfdom, PyBullet) print straight to file descriptors 1 and 2.

handmap reports problems itself, with messages that name the file; the libraries' own lines would only confuse,
and on stdout they would corrupt `--json` output.
"""

from __future__ import annotations

import contextlib
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def silenced(*fds: int) -> Iterator[None]:
    """Point the given file descriptors (default: 1 and 2) at /dev/null for the duration of the block."""
    fds = fds or (1, 2)
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    saved = [os.dup(fd) for fd in fds]
    try:
        with open(os.devnull, "wb") as null:
            for fd in fds:
                os.dup2(null.fileno(), fd)
            yield
    finally:
        for fd, copy in zip(fds, saved):
            os.dup2(copy, fd)
            os.close(copy)
