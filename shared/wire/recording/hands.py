"""The hands of a recording: each hand's folder as the recorder attached it (`hands/<hand>/<file>`), loaded from
there, so that a session replays and verifies on the hand models it ran on, on any machine. A recording made
before hands were attached, or a hand the recorder could not find, falls back to the hand of that name here."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from mcap.reader import make_reader

from shared.core.cache import cache_dir
from shared.models.hands import HandKinematics, load_hand
from shared.models.hands.bundle import bundle_digest, write_hand_files
from shared.wire.recording.writer import RecordingError

ATTACHMENT_PREFIX = "hands/"


def recorded_hand_files(path: Path) -> dict[str, dict[str, bytes]]:
    """hand name -> its folder's files (relative path -> content), as attached to the recording."""
    hands: dict[str, dict[str, bytes]] = {}
    try:
        with Path(path).open("rb") as f:
            for attachment in make_reader(f).iter_attachments():
                if not attachment.name.startswith(ATTACHMENT_PREFIX):
                    continue
                hand, _, file = attachment.name.removeprefix(ATTACHMENT_PREFIX).partition("/")
                if hand and file:
                    hands.setdefault(hand, {})[file] = attachment.data
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read it ({exc.strerror})") from None
    return hands


class RecordedHands:
    """Loads a recording's hands by the names its messages carry, from the files it carries where it has them
    (unpacked once into the cache, under the files' digest), else by name."""

    def __init__(self, path: Path):
        self.files = recorded_hand_files(path)
        self._loaded: dict[str, HandKinematics] = {}

    def folder(self, hand: str) -> Path | None:
        """Where the recorded folder of `hand` is unpacked, or None if the recording does not carry it."""
        files = self.files.get(hand)
        if files is None:
            return None
        out = cache_dir() / "recorded_hands" / bundle_digest(files) / hand
        if not (out / "hand.toml").is_file():
            # unpacked beside, then renamed: a reader never sees half a folder
            partial = write_hand_files(files, out.with_name(f".{hand}.{os.getpid()}.partial"))
            try:
                partial.rename(out)
            except OSError:  # another process unpacked it first
                shutil.rmtree(partial, ignore_errors=True)
        return out

    def load(self, hand: str) -> HandKinematics:
        if hand not in self._loaded:
            folder = self.folder(hand)
            self._loaded[hand] = load_hand(hand if folder is None else folder)
        return self._loaded[hand]
