"""A hand folder as bytes: what a recording carries so that it replays, verifies and shows on a machine that does
not have the folder (a hand given by path, or a built-in hand edited since).

A bundle is the folder's `hand.toml`, its URDF and every mesh the URDF names, by paths relative to the folder;
a mesh outside the folder is stored under `meshes/` with the URDF's reference rewritten, as `hands init` does.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from shared.core.errors import HandFileError
from shared.models.hands.config import HandConfig
from shared.models.hands.urdf_tree import read_tree


def portable_urdf(urdf: Path) -> tuple[str, dict[str, Path]]:
    """The URDF's text with every mesh reference relative to its folder, and those meshes' files by that path."""
    text = urdf.read_text()
    meshes: dict[str, Path] = {}
    for geometry in read_tree(urdf).meshes():
        if geometry.mesh_path is None:
            continue
        rel = Path(geometry.mesh.removeprefix("file://"))
        if rel.is_absolute() or ".." in rel.parts:
            target = Path("meshes") / geometry.mesh_path.name
            text = text.replace(f'"{geometry.mesh}"', f'"{target.as_posix()}"')
            rel = target
        meshes[rel.as_posix()] = geometry.mesh_path
    return text, meshes


def hand_files(config: HandConfig) -> dict[str, bytes]:
    """The bundle of a hand: relative path -> content."""
    text, meshes = portable_urdf(config.urdf)
    files = {"hand.toml": (config.folder / "hand.toml").read_bytes(), config.urdf.name: text.encode()}
    files.update({rel: path.read_bytes() for rel, path in meshes.items()})
    return files


def bundle_digest(files: dict[str, bytes]) -> str:
    """A short name for a bundle's content: the same files, the same folder."""
    digest = hashlib.sha256()
    for rel in sorted(files):
        digest.update(rel.encode() + b"\0" + hashlib.sha256(files[rel]).digest())
    return digest.hexdigest()[:16]


def write_hand_files(files: dict[str, bytes], out: Path) -> Path:
    """A hand folder at `out` from a bundle; paths that would leave the folder are refused."""
    if "hand.toml" not in files:
        raise HandFileError(f"{out}: the recorded hand has no hand.toml")
    out = Path(out)
    for rel, data in files.items():
        path = out / rel
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            raise HandFileError(f"{out}: a recorded hand file would leave its folder: {rel!r}")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    return out
