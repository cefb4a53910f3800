"""results.json: what was measured, with what parameters and software, in one JSON document.

Written with `allow_nan=False`: a value that is not finite is a bug to surface, not a number to store; a metric
without frames is `null` with a `note` saying why.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from shared import __version__
from shared.apps.evaluation.metrics import CYLINDER_FINGERS, METRICS, UNITS
from shared.apps.evaluation.suite import EvalConfig, ordered_entries, sweep_table
from shared.core.paths import PROJECT_ROOT
from shared.models.human.motions import PH_TOUCH
from shared.wire.recording.stack import versions

DISTRIBUTIONS = ("numpy", "scipy", "pin", "pybullet", "matplotlib")


def software() -> dict[str, Any]:
    packages = versions(DISTRIBUTIONS)
    repo = PROJECT_ROOT
    commit, dirty = None, None
    try:
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout
        dirty = bool(status.strip())
    except (OSError, subprocess.SubprocessError):
        pass
    return {
        "handmap": __version__,
        "git_commit": commit,
        "git_dirty": dirty,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        **packages,
    }


GRASP_KEYS = (
    "hand",
    "mapping",
    "experiment",
    "grasped",
    "touching",
    "grasp_fingers",
    "held",
    "enforced_mapping",
    "contact_time_s",
    "contact_gain",
)


def grasps(entries: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per (hand, mapping, experiment) with an object: whether it grasped, and which TH fingers touched."""
    return [{k: e[k] for k in GRASP_KEYS} for e in entries if "grasped" in e]


def grasp_success(rows: list[dict[str, Any]]) -> dict[str, dict[str, dict[str, int]]]:
    """experiment -> mapping -> {"grasped", "runs"} over the hands."""
    out: dict[str, dict[str, dict[str, int]]] = {}
    for g in rows:
        cell = out.setdefault(g["experiment"], {}).setdefault(g["mapping"], {"grasped": 0, "runs": 0})
        cell["runs"] += 1
        cell["grasped"] += int(g["grasped"])
    return out


def build_results(config: EvalConfig, raw: dict[str, Any], command: str | None = None) -> dict[str, Any]:
    main = raw["main"]
    by_pair = {(r["hand"], r["mapping"]): r["parameters"] for r in main}
    mapping_params = {h: {m: by_pair[(h, m)] for m in config.mappings if (h, m) in by_pair} for h in config.hands}
    sweep = None
    if config.sweep:
        sweep = {
            "hand": config.sweep_hand,
            "experiment": "tip_to_tip",
            "simulated": False,
            "points": sweep_table(config, raw),
        }
    settings = config.settings
    runs = [
        {
            "hand": r["hand"],
            "mapping": r["mapping"],
            "overrides": r["overrides"],
            "seconds": r["seconds"],
            "workspace_from_cache": r["workspace_from_cache"],
            "experiments": r["runs"],
        }
        for r in [*main, *raw["sweep_runs"]]
    ]
    entries = ordered_entries(config, main)
    grasp_rows = grasps(entries)
    return {
        "hands": list(config.hands),
        "mappings": list(config.mappings),
        "experiments": list(config.experiments),
        "metrics": {m: {"unit": UNITS[m]} for m in METRICS},
        "results": entries,
        "grasps": grasp_rows,
        "grasp_success": grasp_success(grasp_rows),
        "tip_contacts": sorted(
            (c for r in main for c in r["tip_contacts"]),
            key=lambda c: (config.hands.index(c["hand"]), config.mappings.index(c["mapping"])),
        ),
        # per hand and mapping: the tip-to-tip metrics with the collision step and without it (null: not compared)
        "collision_effect": [row for r in main for row in r.get("collision_effect", [])]
        if config.collision_compare
        else None,
        "sweep": sweep,
        "parameters": {
            "mapping": mapping_params,
            "evaluation": {
                **asdict(settings),
                "steps_per_frame": settings.steps_per_frame,
                "ph_touch_m": PH_TOUCH,
                "cylinder_metric_fingers": list(CYLINDER_FINGERS),
                "sweep_values": {p: {"mapping": m, "values": list(v)} for p, (m, v) in config.sweep_values.items()}
                if config.sweep
                else None,
            },
        },
        "software": software(),
        "timing": {"wall_s": raw["wall_s"], "jobs": config.jobs, "runs": runs},
        "command": command,
    }


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    return value


def write_results(results: dict[str, Any], path: Path) -> Path:
    path.write_text(json.dumps(_plain(results), indent=1, allow_nan=False) + "\n")
    return path
