"""Fingertip inverse kinematics: Levenberg–Marquardt with Sugihara's robust damping, position first.

All active fingers are solved together, as one least-squares problem over their joints, because a finger's
position target may follow the thumb: target_f = base_f + c_f · (thumb tip), c_f ∈ [0, 1] (the mapper sets
c_f = k_f, so at k_f = 1 the task is the thumb→finger vector). The task's Jacobian is J_f − c_f J_thumb: the
thumb moves towards the finger as well as the finger towards the thumb, so thumb and finger meet wherever both
can reach, even where the thumb's own target is out of reach.

Per iteration:
- position tasks, stacked and weighted: every finger's task weight 1, the thumb's own target weight
  `THUMB_WEIGHT` while some finger follows the thumb (so a thumb target out of reach costs the thumb–finger
  contact at most ~THUMB_WEIGHT² of the thumb's error), else 1;
- joint limits as an active set: a joint at a limit whose gradient pushes it outwards is frozen for the step
  from the start, and a joint that the step would take past a limit stops there while the others are solved
  again (so a contact that lies at a joint limit, as on the three-finger hand, is still reached); every step is
  projected into the limits;
- the step is damped least squares with λ = E + w̄ (E = ½|W e|², w̄ the bias damping; Sugihara 2009);
- the orientation tasks act only in the (damped) null space of the stacked position tasks, so where position and
  orientation cannot both hold, the position holds and the orientation is the closest admissible one;
- a trust region `MAX_STEP` caps the largest joint change of one iteration.
The iteration stops when every active position error is within tolerance, at the iteration cap, or when an
iteration reduces the weighted squared error by less than 1 − STALL (a target out of reach, or moving faster
than the joints may follow): the next frame continues from there (warm start). The work happens in the root
link's frame, where Pinocchio computes; the targets are moved there once per frame. The iteration itself is
compiled (`ik_kernel.py`), on the hand's kinematic tree read off its Pinocchio model; the terms it takes are the
named pieces of `ik_terms.py`, lowered into one `IKProblem`, and its settings one `IKSettings`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shared.algorithms.mapping import ik_kernel
from shared.algorithms.mapping.ik_terms import (
    FingerJoints,
    FingertipOrientations,
    FingertipPositions,
    HandFrame,
    IKSettings,
    JointLimits,
    PostureTask,
    ThumbCoupling,
    lower,
    no_posture,
)
from shared.models.hands import HandKinematics
from shared.models.hands.tree import TipKinematics

STALL = 0.95  # an accepted step that keeps more than this share of the weighted squared error is the last
# of the frame: a step that gains under 5 % is not worth its cost inside the frame, the next frame goes on
MAX_STEP = 0.15  # [rad] largest joint change of one iteration: a trust region near singular configurations
THUMB_WEIGHT = 0.01  # [-] weight of the thumb's own position target while some finger follows the thumb
MAX_DAMPING_GROWTH = 1e4  # [-] a step rejected with the damping raised this much ends the iteration
LIMIT_EPS = 1e-9  # [rad] a joint this close to a limit counts as at the limit
SECONDARY_ITERATIONS = 1  # [-] iterations per frame at most once every position is within tolerance
SECONDARY_MAX_STEP = 0.03  # [rad] largest joint change of the secondary task in one iteration
SECONDARY_DAMPING = 1e-3  # [-] damping of the secondary (orientation) solve
SECONDARY_TOLERANCE = 1e-3  # [rad] a secondary step smaller than this (every position within tolerance) ends it
ACTIVE_SET_PASSES = 4  # [-] damped solves per step at most, each freezing the joints the last took out of the box


def ik_settings(damping: float, tolerance: float, max_iterations: int) -> IKSettings:
    """The solver's settings: the mapping's damping w̄ [-], tolerance [m] and iteration cap, and this module's
    constants."""
    return IKSettings(
        damping=float(damping),
        tolerance=float(tolerance),
        max_iterations=int(max_iterations),
        stall=STALL,
        max_step=MAX_STEP,
        thumb_weight=THUMB_WEIGHT,
        max_damping_growth=MAX_DAMPING_GROWTH,
        limit_eps=LIMIT_EPS,
        secondary_iterations=SECONDARY_ITERATIONS,
        secondary_max_step=SECONDARY_MAX_STEP,
        secondary_damping=SECONDARY_DAMPING,
        secondary_tolerance=SECONDARY_TOLERANCE,
        active_set_passes=ACTIVE_SET_PASSES,
    )


class IKResult(NamedTuple):
    q: np.ndarray  # (nq,) [rad]
    target: np.ndarray  # (F, 3) final position targets [m]
    position_error: np.ndarray  # (F,) [m], 0 for inactive fingers
    orientation_error: np.ndarray  # (F,) [rad], 0 for inactive fingers
    iterations: int
    converged: bool


class FingertipIK:
    def __init__(self, hand: HandKinematics, tips: TipKinematics | None = None):
        """`tips`: the hand's `TipKinematics`, whose tree and frame the IK shares (default: its own)."""
        self.hand = hand
        tips = tips if tips is not None else TipKinematics(hand)
        self.tree = tips.tree
        groups = [np.asarray(hand.finger_joint_index[f], dtype=np.int64) for f in hand.fingers]
        self.fingers = FingerJoints(np.concatenate(groups), np.cumsum([0] + [len(g) for g in groups]).astype(np.int64))
        self.frame = HandFrame(*tips.hand_frame)
        # Writable copies: the kernels' one compiled signature (`tree.kernel_array`).
        self.lower, self.upper = np.array(hand.lower), np.array(hand.upper)
        self.thumb = hand.fingers.index("thumb")
        # The fixed part of every frame's problem as compiled callers take it (`hybrid_kernel.hybrid_ik`): plain
        # tuples, which Numba's dispatcher types in C (named ones it types in Python).
        self.plain_hand = (
            (tuple(self.tree.joints), tuple(self.tree.tips)),
            tuple(self.fingers),
            tuple(self.frame),
            self.lower,
            self.upper,
        )

    def solve(
        self,
        q0: np.ndarray,
        positions: FingertipPositions,
        coupling: np.ndarray,
        orientations: FingertipOrientations,
        settings: IKSettings,
        *,
        frame_step: float = np.inf,
        posture: PostureTask | None = None,
    ) -> IKResult:
        """Move the active fingers from q0 [rad] towards their `positions`, each finger's target following the
        thumb tip by its `coupling` (F,) [-] (the thumb's must be 0), each finger's joints towards the `posture`
        (default: none) and, in what these leave free, towards the `orientations`, hand frame. Inactive fingers
        keep q0 exactly. No joint ends further than `frame_step` [rad] from q0.

        Levenberg–Marquardt from q0: evaluate a point; accept it if it lowers the cost (or every task holds), else
        go back to the best point with μ × 8; from the point, a box-constrained damped step (active-set passes
        of damped least squares), capped at `MAX_STEP`."""
        n_f = len(self.hand.fingers)
        if not positions.active.any():
            return IKResult(q0.copy(), np.zeros((n_f, 3)), np.zeros(n_f), np.zeros(n_f), 0, True)
        problem = lower(
            self.tree,
            self.fingers,
            self.frame,
            JointLimits(self.lower, self.upper, frame_step),
            q0,
            positions,
            ThumbCoupling(coupling, self.thumb),
            orientations,
            no_posture(q0, n_f) if posture is None else posture,
        )
        q, target, pos_err, rot_err, iterations, converged = ik_kernel.solve_from_python(problem, settings)
        return IKResult(q, target, pos_err, rot_err, int(iterations), bool(converged))
