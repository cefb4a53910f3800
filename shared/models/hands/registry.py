"""Finding hands: built-in ones in the repository's `hands/`, extra folders on `HANDMAP_HANDS_PATH`, or a path.

A hand is a folder holding `hand.toml` and its URDF (hands/README.md). Nothing is read at import: the search path
is taken from the environment when a hand is looked up.
"""

from __future__ import annotations

import os
from pathlib import Path

from shared.core.errors import HandFolderError, HandmapError, ParameterError, UnknownHandError
from shared.core.paths import PROJECT_ROOT
from shared.models.hands.config import HandConfig, load_hand_config
from shared.models.hands.kinematics import HandKinematics

HANDS_PATH_ENV = "HANDMAP_HANDS_PATH"
# The built-in primary hand of each side: the left one is the right one mirrored (tools/make_hand_urdfs.py).
PRIMARY_BY_SIDE = {"right": "paradigmatic", "left": "paradigmatic_left"}


def builtin_hands_dir() -> Path:
    return PROJECT_ROOT / "hands"


def search_dirs() -> list[Path]:
    """Folders whose sub-folders are hands: `HANDMAP_HANDS_PATH` entries first, then the built-in hands."""
    extra = [Path(p) for p in os.environ.get(HANDS_PATH_ENV, "").split(os.pathsep) if p]
    return [*extra, builtin_hands_dir()]


def _hand_folders() -> dict[str, Path]:
    found: dict[str, Path] = {}
    for base in search_dirs():
        if not base.is_dir():
            continue
        for sub in sorted(base.iterdir()):
            if (sub / "hand.toml").is_file():
                found.setdefault(sub.name, sub)
    return found


def hand_names() -> list[str]:
    return list(_hand_folders())


def find_hand(name_or_path: str | Path) -> Path:
    """The folder of a hand given by name, or by the path of its folder (or of its hand.toml)."""
    path = Path(name_or_path)
    if path.name == "hand.toml":
        path = path.parent
    if (path / "hand.toml").is_file() and (os.sep in str(name_or_path) or path.is_absolute() or path.exists()):
        return path
    folders = _hand_folders()
    if str(name_or_path) in folders:
        return folders[str(name_or_path)]
    if os.sep in str(name_or_path) or str(name_or_path).startswith("."):  # meant as a path
        why = "holds no hand.toml" if path.is_dir() else "does not exist"
        raise HandFolderError(str(name_or_path), why, list(folders))
    raise UnknownHandError(str(name_or_path), list(folders))


def load_config(name_or_path: str | Path) -> HandConfig:
    return load_hand_config(find_hand(name_or_path))


def load_hand(name_or_path: str | Path) -> HandKinematics:
    """Load a hand by name or folder path into its kinematics (config checked against the URDF)."""
    return HandKinematics(load_config(name_or_path))


def hand_locations(hands: list[str]) -> dict[str, str]:
    """name (as hand.toml gives it, as the messages carry it) -> where the hand is, for hands given by location;
    a hand this process cannot load is left out (its figures, its recorded files are skipped)."""
    out = {}
    for location in hands:
        try:
            out[load_config(location).name] = location
        except HandmapError:
            continue
    return out


def primary_for_side(primary: HandKinematics, side: str) -> HandKinematics:
    """`primary` where it is of `side`; else its mirror twin, the built-in primary hand of `side` (the same joints,
    mirrored): a left target mapped from the right PH's frames (`handmap run --mirror`) is mapped from the left PH,
    the same joint angles mirrored. `ParameterError` for a primary hand without a twin."""
    if primary.config.side == side:
        return primary
    if PRIMARY_BY_SIDE.get(primary.config.side) != primary.name:
        raise ParameterError(
            f"primary hand {primary.name!r} is a {primary.config.side} hand and has no mirror twin for a {side} "
            f"target hand (the built-in primaries have one: {PRIMARY_BY_SIDE})"
        )
    twin = load_hand(PRIMARY_BY_SIDE[side])
    if twin.joint_names != primary.joint_names:
        raise ParameterError(f"{twin.name!r} is not {primary.name!r} mirrored: its joints differ")
    return twin
