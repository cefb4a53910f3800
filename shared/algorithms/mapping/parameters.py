"""The mapping's parameters: the symbols the seed paper leaves open, each named, documented and checked.

Precedence: these defaults < the target hand's `[mapping]` table in hand.toml < explicit overrides.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from shared.core.errors import ParameterError

MODES = ("joint", "cartesian", "distance", "workspace")
RBF_KERNELS = ("thin_plate_spline", "cubic", "linear", "quintic")


@dataclass(frozen=True)
class MappingParameters:
    """Parameters of the hybrid mapping.

    mode: `joint` (k ≡ 0), `cartesian` (k ≡ 1), `distance` (eqs. 17-18) or `workspace` (eqs. 21-22).
    r_in, r_out [m]: distance-based radii around the primary thumb tip; k = 1 inside r_in, 0 beyond r_out.
    s [-]: workspace-based outer hull scale (H_s = H scaled by s about its centroid), s > 1.
    voxel [m]: edge of the voxels the sampled fingertip workspaces are put on; also the step of the grid the RBF
        transition function is tabulated on.
    samples_per_joint [-]: joint-space sampling density of the workspaces (a grid of this many values per joint).
    rbf_kernel: kernel of the RBF interpolant f (scipy.interpolate.RBFInterpolator names).
    ik_damping [-]: Sugihara's bias damping w̄ added to the error-dependent damping E = ½|e|².
    ik_tolerance [m]: fingertip position error below which the IK stops.
    ik_max_iterations [-]: IK iterations per frame at most (warm-started from the previous frame). 2 by default:
        the frames that reach the cap are those whose targets run ahead of what the joints may follow in a frame,
        and the next frame goes on from there, so a lower cap bounds the slowest frames (ubhand4, dlr_hit2: their
        p99 −15 %), with the same contact gaps and the evaluation's figures unchanged but on ubhand4, whose
        redundant thumb ends elsewhere in its null space (shared/algorithms/mapping/README.md).
    orientation_weight [-]: step gain of the orientation task in the position task's null space (0 disables it).
    ik_frame_step [rad]: largest change of any joint the IK makes in one frame, from its warm start: a per-frame
        trust region, so that the command never jumps further than the warm start moves plus this.
    max_joint_velocity [rad/s]: a safety limit on every joint of the command (or the joint's URDF velocity limit
        where that is lower: `HandKinematics.velocity_limits`), applied against the previous
        command over the time between the two PH frames (their stamps; at most 20 ms, `mapper.LIMIT_DT_MAX`, so
        that input returning after a pause resumes smoothly). Only where frames carry time (the services,
        replay): the stateless solve and the benchmark map frames without time.
    collision_avoidance: keep every command clear of self-collision (`collisions.py`): fingers out of each other
        and out of the palm, the pinch kept. Off only to measure what it changes.
    collision_margin [m]: the least distance every checked pair of links keeps in a command (the hand's
        collision model: `shared/models/hands/collision.py`).
    """

    mode: str = "workspace"
    r_in: float = 0.015
    r_out: float = 0.045
    s: float = 1.5
    voxel: float = 0.004
    samples_per_joint: int = 9
    rbf_kernel: str = "thin_plate_spline"
    ik_damping: float = 1e-5
    ik_tolerance: float = 1e-4
    ik_max_iterations: int = 2
    orientation_weight: float = 0.3
    ik_frame_step: float = 0.05
    max_joint_velocity: float = 10.0
    collision_avoidance: bool = True
    collision_margin: float = 0.001

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ParameterError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.rbf_kernel not in RBF_KERNELS:
            raise ParameterError(f"rbf_kernel must be one of {RBF_KERNELS}, got {self.rbf_kernel!r}")
        for name in (
            "r_in",
            "r_out",
            "s",
            "voxel",
            "ik_damping",
            "ik_tolerance",
            "orientation_weight",
            "ik_frame_step",
            "max_joint_velocity",
            "collision_margin",
        ):
            value = getattr(self, name)
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise ParameterError(f"{name} must be a finite number, got {value!r}")
        if self.r_in <= 0:
            raise ParameterError(f"r_in must be > 0 [m], got {self.r_in}")
        if self.r_in >= self.r_out:
            raise ParameterError(f"r_in must be smaller than r_out, got r_in={self.r_in} >= r_out={self.r_out}")
        if self.s <= 1:
            raise ParameterError(f"s must be > 1 (H_s encloses H), got s={self.s}")
        if not 1e-4 <= self.voxel <= 0.05:
            raise ParameterError(f"voxel must be within [0.0001, 0.05] m, got {self.voxel}")
        if not isinstance(self.samples_per_joint, int) or not 2 <= self.samples_per_joint <= 40:
            raise ParameterError(f"samples_per_joint must be an integer within [2, 40], got {self.samples_per_joint}")
        if not isinstance(self.ik_max_iterations, int) or not 1 <= self.ik_max_iterations <= 1000:
            raise ParameterError(f"ik_max_iterations must be an integer within [1, 1000], got {self.ik_max_iterations}")
        if self.ik_damping < 0 or self.ik_tolerance <= 0 or self.orientation_weight < 0:
            raise ParameterError("ik_damping and orientation_weight must be >= 0, ik_tolerance > 0")
        if self.ik_frame_step <= 0:
            raise ParameterError(f"ik_frame_step must be > 0 [rad], got {self.ik_frame_step}")
        if self.max_joint_velocity <= 0:
            raise ParameterError(f"max_joint_velocity must be > 0 [rad/s], got {self.max_joint_velocity}")

        if not isinstance(self.collision_avoidance, bool):
            raise ParameterError(f"collision_avoidance must be true or false, got {self.collision_avoidance!r}")
        if not 0 <= self.collision_margin <= 0.01:
            raise ParameterError(f"collision_margin must be within [0, 0.01] m, got {self.collision_margin}")

    def replace(self, **changes: Any) -> MappingParameters:
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def workspace_key(self) -> dict[str, Any]:
        """The parameters the workspace precompute depends on (its cache key)."""
        return {
            "s": self.s,
            "voxel": self.voxel,
            "samples_per_joint": self.samples_per_joint,
            "rbf_kernel": self.rbf_kernel,
        }


FIELDS = {f.name: f.type for f in dataclasses.fields(MappingParameters)}


def resolve_parameters(
    hand_defaults: Mapping[str, Any] | None = None, overrides: Mapping[str, Any] | None = None
) -> MappingParameters:
    """Defaults < the target hand's [mapping] table < overrides; unknown names are errors."""
    merged: dict[str, Any] = {}
    for source, table in (("hand.toml [mapping]", hand_defaults or {}), ("overrides", overrides or {})):
        for key, value in table.items():
            if key not in FIELDS:
                raise ParameterError(f"{source}: unknown mapping parameter {key!r}; known: {', '.join(FIELDS)}")
            merged[key] = value
    for key in ("samples_per_joint", "ik_max_iterations"):
        if key in merged and isinstance(merged[key], float) and merged[key].is_integer():
            merged[key] = int(merged[key])
    return MappingParameters(**merged)
