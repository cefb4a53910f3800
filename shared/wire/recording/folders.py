"""Where a session's files go when nobody says: `recordings/<UTC time>_<session>/`."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

RECORDINGS = Path("recordings")
RUN_FILE = "run.json"  # what `handmap run` says of a run, written into its folder before the graph starts


def session_folder(session: str, now: datetime | None = None) -> Path:
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%dT%H%M%SZ")
    return RECORDINGS / f"{stamp}_{session}"
