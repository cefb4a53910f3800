"""The hybrid joint–Cartesian mapper (eqs. 1-8): a primary-hand joint vector in, target-hand joint commands out.

`Mapper` holds what depends only on the two hands and the parameters (joint map, Cartesian realization, cached
workspaces); `Mapper.solve` is a pure function of the primary joint vector and the warm start. `MappingSession`
carries the warm start (the previous command) between frames.

Per frame, for every TH finger f with gain k_f:
- q_Q = joint map(q_PH); where every k is 0 the command is q_Q exactly (no IK).
- position input p_f = (1 − k_f) p_Q,f + k_f p_C,f (eq. 6). The thumb's p_C comes from the realization; a finger's
  p_C is the TH thumb tip *as the IK places it* plus the mapped thumb→finger vector, so that where the TH thumb
  cannot reach its own target, thumb and finger still meet when the PH tips meet.
- orientation input: the PH fingertip orientation in its hand frame (eqs. 7-8, base frames sharing the hand
  frame's axes), blended geodesically from o_Q by k_f — where eq. 7 switches at k = 0, the blend keeps the
  command continuous.
- the IK warm start is q_Q + k_f (q_previous − q_Q), so the command tends to q_Q as k_f tends to 0.
- the thumb's gain: 1 in the distance-based realization (eq. 17); in the workspace-based one the largest pair
  gain, its target the k-weighted mean of the pair targets, each first pulled radially into its pair's TH H.
- IK (ik.py): thumb and active fingers in one problem, the thumb→finger tasks weighted 1 and the thumb's own
  target `THUMB_WEIGHT`, so the tips meet where both can reach even when the thumb target is out of reach; no
  joint moves more than `ik_frame_step` from its warm start in one frame.
- `cartesian` (k ≡ 1) uses the distance-based Cartesian mapping; `joint` is k ≡ 0.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np

from shared.algorithms.mapping import hybrid_kernel
from shared.algorithms.mapping.collisions import CollisionStep
from shared.algorithms.mapping.distance import DistanceCartesian
from shared.algorithms.mapping.ik import FingertipIK, IKResult, ik_settings
from shared.algorithms.mapping.joint_map import JointMap
from shared.algorithms.mapping.parameters import MappingParameters
from shared.algorithms.mapping.workspace import WorkspaceCartesian
from shared.algorithms.mapping.workspace_cache import load_or_build
from shared.algorithms.mapping.workspace_data import Workspaces
from shared.core.errors import ParameterError
from shared.core.rotations import geodesic_angle
from shared.models.hands import HandKinematics
from shared.models.hands.registry import primary_for_side
from shared.models.hands.tree import TipKinematics, kernel_array

LIMIT_DT_MAX = 0.02  # [s] the velocity limit's time step at most: after a pause the command resumes in steps
TASK_WEIGHT_EPS = 0.002  # [m] regularizes the ratio: fingers within a few mm of the nearest weigh alike
TASK_WEIGHT_MIN = 0.01  # [-] the weight of the task of a finger far from the thumb, relative to the nearest
POSTURE_WEIGHT = 0.3  # [m/rad] a finger's pull towards q_Q in the IK at k = 0, falling linearly to 0 at k = 1


class MappingResult(NamedTuple):
    """One frame's output. Rows follow the TH's fingers (`Mapper.fingers`)."""

    q: np.ndarray  # (nq_TH,) joint command [rad], finite and within limits
    k: np.ndarray  # (F,) transition gains [-]
    target_position: np.ndarray  # (F, 3) fingertip position inputs, TH hand frame [m]
    position_residual: np.ndarray  # (F,) |input − reached| [m]
    orientation_residual: np.ndarray  # (F,) [rad]
    iterations: int
    converged: bool
    compute_ns: int


class Mapper:
    def __init__(
        self,
        primary: HandKinematics,
        target: HandKinematics,
        params: MappingParameters,
        workspaces: Workspaces | None = None,
    ):
        if primary.config.role != "primary":
            raise ParameterError(f"{primary.name!r} is not a primary hand (role = {primary.config.role!r})")
        if target.config.role != "target":
            raise ParameterError(f"{target.name!r} is not a target hand (role = {target.config.role!r})")
        self.primary, self.target, self.params = primary, target, params
        # The PH's fingertips as the target's side sees them: a target of the other side (a left robot hand from
        # the right PH's frames, `--mirror`) is mapped from the PH's mirror twin, the same joint angles mirrored.
        seen = primary_for_side(primary, target.config.side)
        self.mirrored = seen is not primary
        self.fingers = target.fingers
        self.joint_map = JointMap(primary, target)
        self.distance = DistanceCartesian(seen, target, params)
        self.workspace: WorkspaceCartesian | None = None
        self.workspace_from_cache: bool | None = None
        if params.mode == "workspace":
            if workspaces is None:
                workspaces, self.workspace_from_cache = load_or_build(seen, target, params)
            self.workspace = WorkspaceCartesian(seen, target, workspaces)
        self.ph_tips = TipKinematics(seen)  # the per-frame path's compiled forward kinematics, one per hand
        self.th_tips = TipKinematics(target)
        self.ik = FingertipIK(target, self.th_tips)
        # The IK's settings, frame step [rad] and orientation weight [-] as its compiled signature takes them.
        self._ik_settings = tuple(ik_settings(params.ik_damping, params.ik_tolerance, params.ik_max_iterations))
        self._ik_frame_step = float(params.ik_frame_step)
        self._orientation_weight = float(params.orientation_weight)
        self.collisions = CollisionStep(target, params.collision_margin) if params.collision_avoidance else None
        # [rad/s] per joint: the safety limit, or the hand's own top speed (its URDF) where that is lower, so a
        # command never asks a joint to run faster than the hand can (a simulated or real hand that cannot
        # follow lags behind and reaches the pinch along another path than the one commanded).
        self._top_speeds = np.minimum(params.max_joint_velocity, target.velocity_limits)
        self._orientation_input = np.tile(np.eye(3), (len(self.fingers), 1, 1))  # the last IK frame's
        ph_index = {f: i for i, f in enumerate(primary.fingers)}
        self._sources = np.array([ph_index[target.config.finger(f).source] for f in target.fingers], dtype=np.intp)
        self._thumb = target.fingers.index("thumb")
        self._ph_thumb = ph_index["thumb"]
        if params.mode != "joint" or self.collisions is not None:
            self._warm_up()

    def gains(self, ph_tips: np.ndarray) -> np.ndarray:
        """k (F,) for the PH fingertips (F_PH, 3): all a frame needs when every k is 0 (the joint phase)."""
        mode = self.params.mode
        if mode == "workspace":
            assert self.workspace is not None
            return self.workspace.gains(ph_tips)
        return self.distance.gains(ph_tips) if mode == "distance" else np.ones(len(self.fingers))

    def targets(self, ph_tips: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(thumb target (3,), finger offsets from the thumb (F, 3)) for the PH fingertips and their gains k."""
        if self.params.mode == "workspace":
            assert self.workspace is not None
            return self.workspace.targets(ph_tips, k)
        return self.distance.thumb_target(ph_tips), self.distance.offsets(ph_tips)

    def solve(
        self, q_primary: np.ndarray, warm_start: np.ndarray | None = None, dt: float | None = None
    ) -> MappingResult:
        """Map one PH joint vector; `warm_start` is the previous command (None: start from the joint map). With
        `dt` [s], the time since the previous command's PH frame, the command is velocity-limited against it.
        Last, the collision step (`collisions.py`) within the joint limits, the velocity limit's box and, from
        the warm start, the IK's trust region.
        `compute_ns` is the whole of this call: the velocity limit and the collision step are part of what the
        command costs."""
        started = time.perf_counter_ns()
        lower, upper = self.target.lower, self.target.upper
        box = None  # the velocity limit's box inside the joint limits (lower, upper), where frames carry time
        if warm_start is not None and dt is not None:
            step = self._top_speeds * min(max(dt, 0.0), LIMIT_DT_MAX)
            box = np.maximum(lower, warm_start - step), np.minimum(upper, warm_start + step)
        result = self._solve(q_primary, warm_start, box)
        q = result.q
        trust = self.params.ik_frame_step
        mapped_trust = trust
        if box is not None:
            q = self.target.clamp(np.minimum(np.maximum(q, box[0]), box[1]))  # (a warm start off the limits)
            if self.collisions is not None:
                lower, upper = box
                mapped_trust = math.inf
        if self.collisions is not None:
            # From a warm start, no joint moved further from the previous command than its input may move, or
            # than the input already is: the correction continues the last frame's instead of jumping, and the
            # previous command (clear, inside this box) is its fall-back where a deep overlap cannot be cleared.
            # The IK's joints (k > 0) may move its trust region; the joint-mapped ones follow the joint map as
            # fast as the velocity limit lets them, and so may their correction: held to the trust region, a
            # finger pushed aside lagged behind its pusher frame after frame (a person's keypoints at 30 Hz, the
            # velocity limit 0.2 rad a frame: the Shadow hand's ring pushed into its palm by the little finger on
            # its way to the thumb, and then in the thumb's way). Without time (the stateless solve) there is no
            # velocity limit: the trust region bounds them too.
            cleared = self.collisions(q, result.k, lower, upper, warm_start, trust, mapped_trust)
            if cleared is not q:
                q = cleared
                result = self._residuals_at(result, q)
        return result._replace(q=q, compute_ns=time.perf_counter_ns() - started)

    def _residuals_at(self, result: MappingResult, q: np.ndarray) -> MappingResult:
        """`result`'s residuals at the command q the collision step made of its IK's: what the command reaches."""
        active = result.k > 0.0
        if not active.any():
            return result
        pos, rot = self.th_tips.poses(q)
        position = np.where(active, np.linalg.norm(pos - result.target_position, axis=1), 0.0)
        orientation = np.where(active, geodesic_angle(rot, self._orientation_input), 0.0)
        return result._replace(position_residual=position, orientation_residual=orientation)

    def _solve(
        self, q_primary: np.ndarray, warm_start: np.ndarray | None, box: tuple[np.ndarray, np.ndarray] | None = None
    ) -> MappingResult:
        """The mapping before the velocity limit (`compute_ns` 0: `solve` times the whole); the IK within `box`
        (lower, upper) [rad] where given: stepping inside the velocity limit, not clipped to it joint by joint
        afterwards, which turns the step off its direction and lets a redundant finger drift off its target."""
        q_ph = self.primary.check(q_primary)
        q_q = self.joint_map(q_ph)
        n_f = len(self.fingers)
        zeros = np.zeros(n_f)
        if self.params.mode == "joint":
            return MappingResult(q_q, zeros, np.zeros((n_f, 3)), zeros, zeros, 0, True, 0)
        ph_pos, ph_rot = self.ph_tips.poses(q_ph)
        k = self.gains(ph_pos)
        active = k > 0.0
        if not active.any():
            return MappingResult(q_q, k, np.zeros((n_f, 3)), zeros, zeros, 0, True, 0)
        thumb_target, offsets = self.targets(ph_pos, k)
        res = self._ik(q_q, ph_pos, ph_rot, k, thumb_target, offsets, warm_start, box)
        q = self.target.clamp(res.q)
        if not np.all(np.isfinite(q)):  # never reached in practice; the guard keeps the safety promise
            q = q_q
        return MappingResult(
            q,
            k,
            res.target,
            res.position_error,
            res.orientation_error,
            res.iterations,
            res.converged,
            0,
        )

    def _ik(
        self,
        q_q: np.ndarray,
        ph_pos: np.ndarray,
        ph_rot: np.ndarray,
        k: np.ndarray,
        thumb_target: np.ndarray,
        offsets: np.ndarray,
        warm_start: np.ndarray | None,
        box: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> IKResult:
        """The IK of a frame with some k > 0, from the joint map q_q, the PH tips and the realization's targets."""
        # The TH tips at q_Q, the IK's inputs and the IK itself, one compiled call (`hybrid_kernel.hybrid_ik`):
        # position input (1 − k) p_Q + k p_C, the thumb coupled to no one; o_input o_Q blended geodesically towards
        # o_map by k; the warm start the previous command for the active fingers (so that no joint moves more than
        # ik_frame_step in a frame), the posture pull towards q_Q at weight POSTURE_WEIGHT (1 − k), to which the
        # input tends as k → 0, so leaving the Cartesian phase converges to the joint map continuously. Each
        # finger's position task weighs by how near its PH finger is to the PH thumb, relative to the nearest (1 for
        # the nearest, down to TASK_WEIGHT_MIN): when several fingers follow the thumb at once (the Cartesian
        # baseline, a grasp), the thumb goes to the finger it is meeting instead of a compromise between all.
        has_warm = warm_start is not None
        hand = self.ik.plain_hand
        if box is not None:  # (the same tuple with other bounds: the kernel's one compiled signature)
            hand = (*hand[:3], kernel_array(box[0]), kernel_array(box[1]))
        q, target, position_error, orientation_error, iterations, converged, rotation = hybrid_kernel.hybrid_ik(
            q_q,
            ph_pos,
            ph_rot,
            k,
            np.asarray(thumb_target, dtype=float),
            offsets,
            self._sources,
            self._thumb,
            self._ph_thumb,
            kernel_array(warm_start) if warm_start is not None else q_q,  # (has_warm)
            has_warm,
            POSTURE_WEIGHT,
            TASK_WEIGHT_EPS,
            TASK_WEIGHT_MIN,
            hand,
            self._ik_frame_step,
            self._orientation_weight,
            self._ik_settings,
        )
        self._orientation_input = rotation  # (F, 3, 3) hand frame: the residuals after the collision step
        return IKResult(q, target, position_error, orientation_error, int(iterations), bool(converged))

    def _warm_up(self) -> None:
        """Compile the per-frame kernels now (or load them from Numba's cache), with the argument types of every
        frame, so that a service's first Cartesian frame does not wait for the compiler."""
        if self.collisions is not None:
            self.collisions(self.target.neutral(), np.zeros(len(self.fingers)), self.target.lower, self.target.upper)
            self.collisions.closest(self.target.neutral(), np.zeros(len(self.fingers)))
        if self.params.mode == "joint":
            return
        q_ph = self.primary.neutral()
        ph_pos, ph_rot = self.ph_tips.poses(q_ph)
        self.gains(ph_pos)
        self.distance.gains(ph_pos)  # in every mode: the evaluation's reference gains use them
        q_q = self.joint_map(q_ph)
        k = np.full(len(self.fingers), 0.5)
        self._ik(q_q, ph_pos, ph_rot, k, ph_pos[self._ph_thumb].copy(), np.zeros((len(self.fingers), 3)), q_q)


class MappingSession:
    """A mapper plus what carries over between frames: the warm start and the previous result.

    A session starts where the hand rests (`HandKinematics.neutral`, the pose the simulator starts in and a robot
    hand's driver homes to): its first stamped frame is velocity-limited against that pose as a frame after a
    pause is (`LIMIT_DT_MAX`), so the commands move the hand from rest to the mapping at its joints' top speeds,
    each one through the collision step: the first mapped pose asked for at once can be a radian from rest, and a
    hand sent there in one command takes its own path, through its other fingers."""

    def __init__(self, mapper: Mapper):
        self.mapper = mapper
        self.previous: MappingResult | None = None
        self.previous_stamp_ns: int | None = None
        self.warm: np.ndarray = mapper.target.neutral()  # (nq,) [rad] the previous command: the next frame's warm start

    def resume(self, command: np.ndarray, stamp_ns: int | None) -> None:
        """Go on from a command made elsewhere (a recording's), for the frame stamped `stamp_ns` [ns]: the next
        frame is mapped as the process that made it mapped the next one."""
        self.warm, self.previous_stamp_ns = np.asarray(command, dtype=float), stamp_ns

    def step(self, q_primary: np.ndarray, stamp_ns: int | None = None) -> MappingResult:
        """Map the next frame; with its stamp [ns] (and the previous frame's), the command is velocity-limited."""
        warm = self.warm
        dt = None
        if stamp_ns is not None:
            dt = LIMIT_DT_MAX if self.previous_stamp_ns is None else (stamp_ns - self.previous_stamp_ns) / 1e9
        result = self.mapper.solve(q_primary, warm, dt)
        self.previous, self.previous_stamp_ns, self.warm = result, stamp_ns, result.q
        return result

    def reset(self) -> None:
        """Back to the start: the hand at rest, no frame before."""
        self.previous = self.previous_stamp_ns = None
        self.warm = self.mapper.target.neutral()
