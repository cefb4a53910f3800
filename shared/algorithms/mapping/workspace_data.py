"""What the workspace-based realization (eqs. 19-22) knows of a pair of hands: the data types, and their identity.

A `Workspaces` depends only on the two hands and the cache-key parameters: `workspace_build` computes it,
`workspace_cache` stores it under `workspace_key`, `workspace` reads it per frame.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from shared.algorithms.mapping.parameters import MappingParameters
from shared.models.hands import HandKinematics
from shared.models.hands.digest import model_digest

FORMAT_VERSION = 2  # bump when what is cached, or how it is computed, changes


@dataclass(frozen=True)
class Hull:
    """A convex hull of voxel corners, in the hand frame [m]."""

    equations: np.ndarray  # (m, 4): n · p + c <= 0 inside, |n| = 1
    vertices: np.ndarray  # (v, 3)
    centroid: np.ndarray  # (3,) volumetric centroid
    volume: float  # [m^3]

    def gauge(self, p: np.ndarray) -> np.ndarray:
        """ρ(p) >= 0 with ρ <= 1 inside H and ρ <= s inside H scaled by s about the centroid; p is (..., 3)."""
        n, c = self.equations[:, :3], self.equations[:, 3]
        heights = -(n @ self.centroid + c)  # distance of the centroid to each facet, > 0
        return np.max(((p - self.centroid) @ n.T) / heights, axis=-1)


@dataclass(frozen=True)
class PairWorkspace:
    """One thumb–finger pair's precomputed data. Positions in each hand's own hand frame [m]."""

    finger: str  # TH finger name
    source: str  # PH finger it follows
    ph_hull: Hull
    th_hull: Hull | None  # None: the TH thumb and finger workspaces do not meet (at this voxel size)
    th_centroid: np.ndarray  # (3,) TH g (where the TH workspaces come closest, when they do not meet)
    b: float  # scale about TH g (eq. 20)
    grid_origin: np.ndarray  # (3,) position of grid node (0, 0, 0)
    grid_step: float
    grid: np.ndarray  # (nx, ny, nz) f at the nodes, in [0, 1]
    ph_voxels: int = 0  # voxels both PH fingertips reach (B_PHH)
    th_voxels: int = 0  # voxels both TH fingertips reach (B_THH); 0 where they do not meet


@dataclass(frozen=True)
class Workspaces:
    """Every thumb–finger pair's data for one pair of hands and cache-key parameters."""

    pairs: tuple[PairWorkspace, ...]  # one per TH finger other than the thumb, in TH finger order
    key: str  # workspace_key of the hands and parameters it was built for
    build_seconds: float  # [s] how long the build took (kept in the cache)


def workspace_key(primary: HandKinematics, target: HandKinematics, params: MappingParameters) -> str:
    """32 hex digits naming the data of this pair of hands and parameters: a digest of both hands' URDF and
    hand.toml, `FORMAT_VERSION` and the cache-key parameters (and, where a hand is left, the sides: its data is
    built in its right twin's coordinates)."""
    sides = (
        {"sides": [primary.config.side, target.config.side]}
        if "left" in (primary.config.side, target.config.side)
        else {}
    )
    fields = json.dumps({"v": FORMAT_VERSION, **params.workspace_key(), **sides}, sort_keys=True).encode()
    return model_digest((primary, target), fields).hexdigest()[:32]
