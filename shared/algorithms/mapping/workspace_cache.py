"""The workspace cache: one compressed .npz per pair of hands and cache-key parameters.

Files live in `shared.core.cache.cache_dir()` under `workspaces/<PH>--<TH>--<key>.npz` (`workspace_data.workspace_key`);
writes are atomic, and a missing, unreadable or stale file is rebuilt (`workspace_build.build_workspaces`).
"""

from __future__ import annotations

import io
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from shared.algorithms.mapping.parameters import MappingParameters
from shared.algorithms.mapping.workspace_build import build_workspaces
from shared.algorithms.mapping.workspace_data import Hull, PairWorkspace, Workspaces, workspace_key
from shared.core.cache import cache_dir, write_atomically
from shared.models.hands import HandKinematics

log = logging.getLogger(__name__)


def _hull_arrays(prefix: str, hull: Hull | None) -> dict[str, np.ndarray]:
    if hull is None:
        return {}
    return {
        f"{prefix}_eq": hull.equations,
        f"{prefix}_v": hull.vertices,
        f"{prefix}_g": hull.centroid,
        f"{prefix}_vol": np.array(hull.volume),
    }


def _hull_from(data: dict, prefix: str) -> Hull | None:
    if f"{prefix}_eq" not in data:
        return None
    return Hull(data[f"{prefix}_eq"], data[f"{prefix}_v"], data[f"{prefix}_g"], float(data[f"{prefix}_vol"]))


def save(ws: Workspaces, path: Path) -> None:
    arrays: dict[str, np.ndarray] = {}
    meta: dict[str, Any] = {"key": ws.key, "build_seconds": ws.build_seconds, "pairs": []}
    for i, p in enumerate(ws.pairs):
        meta["pairs"].append(
            {
                "finger": p.finger,
                "source": p.source,
                "b": p.b,
                "grid_step": p.grid_step,
                "ph_voxels": p.ph_voxels,
                "th_voxels": p.th_voxels,
            }
        )
        arrays.update(_hull_arrays(f"p{i}_ph", p.ph_hull))
        arrays.update(_hull_arrays(f"p{i}_th", p.th_hull))
        arrays[f"p{i}_thg"] = p.th_centroid
        arrays[f"p{i}_origin"] = p.grid_origin
        arrays[f"p{i}_grid"] = p.grid
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    # numpy's stubs take any `**arrays` for the keyword `allow_pickle` too (no array here has that name).
    np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
    write_atomically(path, buffer.getvalue())


def load(path: Path) -> Workspaces:
    with np.load(path) as npz:
        data = {k: npz[k] for k in npz.files}
    meta = json.loads(bytes(data["meta"]).decode())
    pairs = []
    for i, p in enumerate(meta["pairs"]):
        ph_hull = _hull_from(data, f"p{i}_ph")
        if ph_hull is None:  # every pair has one: like any missing array, the file is unreadable
            raise KeyError(f"p{i}_ph_eq")
        pairs.append(
            PairWorkspace(
                p["finger"],
                p["source"],
                ph_hull,
                _hull_from(data, f"p{i}_th"),
                data[f"p{i}_thg"],
                p["b"],
                data[f"p{i}_origin"],
                p["grid_step"],
                data[f"p{i}_grid"],
                int(p.get("ph_voxels", 0)),
                int(p.get("th_voxels", 0)),
            )
        )
    return Workspaces(tuple(pairs), meta["key"], meta["build_seconds"])


def cache_path(primary: HandKinematics, target: HandKinematics, params: MappingParameters) -> Path:
    """Where the workspaces of this hand pair and parameters are cached (the file may not exist yet)."""
    key = workspace_key(primary, target, params)
    return cache_dir() / "workspaces" / f"{primary.name}--{target.name}--{key}.npz"


def load_or_build(
    primary: HandKinematics, target: HandKinematics, params: MappingParameters
) -> tuple[Workspaces, bool]:
    """The cached workspaces of this hand pair and parameters, built and cached when missing. (data, from_cache)"""
    key = workspace_key(primary, target, params)
    path = cache_path(primary, target, params)
    if path.is_file():
        try:
            ws = load(path)
            if ws.key == key:
                return ws, True
        except (OSError, ValueError, KeyError) as exc:
            log.warning("workspace cache %s unreadable (%s): rebuilding", path, exc)
    ws = build_workspaces(primary, target, params)
    try:
        save(ws, path)
    except OSError as exc:
        log.warning("cannot write the workspace cache %s (%s); continuing without it", path, exc)
    return ws, False
