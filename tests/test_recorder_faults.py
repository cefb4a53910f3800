"""The recorder when it cannot write: a folder it cannot create, a disk that fills up (a file-size limit gives the
same failing write). It stops with a clear error and no traceback, and what it had written stays recoverable."""

from __future__ import annotations

import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import zenoh

from shared.wire.messages import HandJoints
from shared.wire.recording.reader import session_info
from shared.wire.transport.channels import Outlet
from shared.wire.transport.config import ZenohSettings
from shared.wire.transport.keys import Keys
from tests.support import GIVE_UP_S, Proc, free_port, handmap

FILE_LIMIT = 256 * 1024  # [bytes] the recorder's file-size limit in the disk-full case

pytestmark = pytest.mark.graph


@pytest.fixture(scope="module")
def router():
    port = free_port()
    proc = Proc("router", ["services.router", "--listen", f"tcp/127.0.0.1:{port}"])
    proc.wait_ready()
    yield f"tcp/127.0.0.1:{port}"
    assert proc.stop() == 0, "\n".join(proc.lines[-20:])


def recorder(endpoint: str, out: Path, session: str, limit: int | None = None) -> subprocess.Popen:
    def limit_file_size() -> None:  # in the child, before exec: no Zenoh there yet
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return subprocess.Popen(
        [sys.executable, "-m", "services.recorder", "--session", session, "--connect", endpoint, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=limit_file_size if limit else None,
    )


def test_a_folder_it_cannot_create_is_a_clear_error(router: str, tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    proc = recorder(router, blocker / "session", "unwritable")
    _, err = proc.communicate(timeout=60)
    assert proc.returncode not in (0, None)
    assert "Traceback" not in err, err
    assert str(blocker) in err, err


def test_a_full_disk_stops_the_recorder_and_leaves_a_recoverable_file(router: str, tmp_path: Path) -> None:
    session = "diskfull"
    out = tmp_path / "rec"
    proc = recorder(router, out, session, limit=FILE_LIMIT)
    keys = Keys(session)
    with zenoh.open(ZenohSettings(mode="client", connect=[router]).build()) as z:
        token_seen = threading.Event()
        sub = z.liveliness().declare_subscriber(keys.alive("recorder"), lambda s: token_seen.set(), history=True)
        assert token_seen.wait(GIVE_UP_S), "the recorder never came up"
        glove = Outlet(z, keys.ph_joints, "glove", latest_value=False)
        sent = 0
        deadline = time.monotonic() + GIVE_UP_S  # (give up: the file-size limit stops it after ~600 frames)
        while proc.poll() is None and time.monotonic() < deadline:
            glove.put(HandJoints(hand="paradigmatic", positions=[0.1 * (sent % 7)] * 20, scenario="x" * 400))
            sent += 1
            time.sleep(0.0005)  # the stimulus' pacing; nothing asserted depends on it
        sub.undeclare()
    _, err = proc.communicate(timeout=30)
    assert proc.returncode not in (0, None), err[-2000:]
    assert "Traceback" not in err, err[-3000:]
    assert "session.mcap failed: File too large" in err, err[-2000:]
    broken = out / "session.mcap"
    assert 0 < broken.stat().st_size <= FILE_LIMIT
    fixed = tmp_path / "fixed.mcap"
    run = handmap("recover", str(broken), str(fixed))
    assert run.returncode == 0, run.stdout + run.stderr
    info = session_info(fixed)
    assert info.channels[keys.ph_joints]["messages"] > 100, info.channels
