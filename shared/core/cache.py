"""The user's cache of results that depend only on hand models and parameters (workspaces, contact poses).

Entries are named by a hash of what they depend on, so a changed URDF or hand.toml is a new entry, never a stale
one; deleting the folder only costs the time to compute them again.
"""

from __future__ import annotations

import os
from pathlib import Path

CACHE_ENV = "HANDMAP_CACHE_DIR"


def cache_dir() -> Path:
    """`HANDMAP_CACHE_DIR`, else `$XDG_CACHE_HOME/handmap`, else `~/.cache/handmap` (read at call time)."""
    if explicit := os.environ.get(CACHE_ENV):
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "handmap"


def write_atomically(path: Path, data: bytes) -> None:
    """Write to a temporary file beside `path` and rename it: readers see the old entry or the whole new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
