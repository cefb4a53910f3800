"""Shared fixtures: the hand folders every parametrized hand test runs over."""

from __future__ import annotations

from pathlib import Path

import pytest

from shared.hands import builtin_hands_dir

HAND_FOLDERS = sorted(p for p in builtin_hands_dir().iterdir() if (p / "hand.toml").is_file())


@pytest.fixture(params=HAND_FOLDERS, ids=[p.name for p in HAND_FOLDERS])
def hand_folder(request: pytest.FixtureRequest) -> Path:
    return request.param


@pytest.fixture(autouse=True, scope="session")
def _private_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Workspace caches go to a fresh folder: tests start cold and never touch the user's cache."""
    import os

    os.environ["HANDMAP_CACHE_DIR"] = str(tmp_path_factory.mktemp("handmap-cache"))
