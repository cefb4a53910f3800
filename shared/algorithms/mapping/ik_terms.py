"""The fingertip IK's terms, each a small named piece (in the manner of pink's tasks), and the one typed structure
they are lowered into for the compiled kernel (`ik_kernel.solve(problem, settings)`).

The cost the kernel minimizes per frame, in the root link's frame (`ik.py` documents the method):

    Σ_f  w_f² |base_f + c_f p_thumb(q) − p_f(q)|²          `FingertipPositions` with `ThumbCoupling`
  + Σ_j  pw_j² (posture_j − q_j)²                          `PostureTask`
  + the orientations, in what the two leave free           `FingertipOrientations`

over the joints of the active fingers (`FingerJoints`), within `JointLimits`. The joints' own coupling (a joint
that follows another, URDF mimic) is the tree's (`Joints.source`, `mult`, `offset`): the Jacobian folds it in.

Every term is a NamedTuple of arrays and floats, so that the lowered `IKProblem` is one Numba type: one compiled
signature, whatever the frame (an absent posture is a zero weight, not None). A term holds all fingers' rows at
once (row f the hand's finger f): the mapper computes them so, in one compiled pass, and a per-finger object would
be restacked every frame.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from shared.models.hands.tree import KinematicTree, is_kernel_array, kernel_array


class FingerJoints(NamedTuple):
    """The IK's variables: finger f moves the actuated joints cols[start[f]:start[f + 1]] (hand's canonical order)."""

    cols: np.ndarray  # (Σ joints,) int64 actuated joint indices, finger by finger
    start: np.ndarray  # (F + 1,) int64 each finger's first row in `cols`, then the total


class HandFrame(NamedTuple):
    """The hand frame in the URDF root link's frame: the tasks are given in the hand frame, the kernel works in the
    root link's."""

    rotation: np.ndarray  # (3, 3) root → hand rotation r_t: x_hand = r_t (x_root − origin)
    origin: np.ndarray  # (3,) [m] the hand frame's origin, root link's frame


class JointLimits(NamedTuple):
    """Each joint within [lower, upper] and, from the frame's start q0, within ± frame_step: the box the kernel's
    active set keeps every step in."""

    lower: np.ndarray  # (nq,) [rad]
    upper: np.ndarray  # (nq,) [rad]
    frame_step: float  # [rad] largest change of any joint in one frame (inf: none)


class FingertipPositions(NamedTuple):
    """One position task per fingertip: active finger f's tip to base[f] (plus its `ThumbCoupling`), weighted
    weight[f]. An inactive finger keeps q0 exactly. While some finger follows the thumb, the thumb's own weight is
    the settings' `thumb_weight` instead (the kernel sets it)."""

    active: np.ndarray  # (F,) bool the fingers the IK moves
    base: np.ndarray  # (F, 3) [m] hand frame
    weight: np.ndarray  # (F,) [-]


class ThumbCoupling(NamedTuple):
    """A finger's position target follows the thumb tip: target_f = base_f + c_f · p_thumb, so the task's Jacobian
    is J_f − c_f J_thumb and thumb and finger move towards each other. The thumb's own c is 0."""

    coupling: np.ndarray  # (F,) [-] c_f ∈ [0, 1]
    thumb: int  # the thumb's row in the hand's fingers


class FingertipOrientations(NamedTuple):
    """Each active fingertip's frame towards rotation[f], solved in the damped null space of the position and
    posture tasks: where both cannot hold, the positions do. Weight 0: no orientation task."""

    rotation: np.ndarray  # (F, 3, 3) hand frame
    weight: float  # [-] scale of the orientation step


class PostureTask(NamedTuple):
    """Each joint of finger f towards posture[j] (the joint map's command), weighted weight[f]: the pull that makes
    the IK converge to the joint map as the finger leaves the Cartesian phase. Weight 0 everywhere: no posture."""

    posture: np.ndarray  # (nq,) [rad]
    weight: np.ndarray  # (F,) [m/rad] a radian of posture error costs as much as this many metres of position


class IKProblem(NamedTuple):
    """One frame's IK, lowered: everything `ik_kernel.solve` reads besides its settings, arrays as its one
    compiled signature takes them (`kernel_array`)."""

    tree: KinematicTree
    fingers: FingerJoints
    frame: HandFrame
    limits: JointLimits
    q0: np.ndarray  # (nq,) [rad] the frame's start (warm start)
    positions: FingertipPositions
    coupling: ThumbCoupling
    orientations: FingertipOrientations
    posture: PostureTask


class IKSettings(NamedTuple):
    """The solver's settings: its damping, tolerance and iteration cap (the mapping's parameters) and its constants
    (`ik.py` documents each)."""

    damping: float  # [-] Sugihara's bias damping w̄
    tolerance: float  # [m] a position error below this holds
    max_iterations: int  # [-] per frame
    stall: float  # [-] an accepted step keeping more than this share of the squared error is the frame's last
    max_step: float  # [rad] largest joint change of one iteration
    thumb_weight: float  # [-] the thumb's own position weight while some finger follows it
    max_damping_growth: float  # [-] a step rejected with the damping raised this much ends the iteration
    limit_eps: float  # [rad] a joint this close to a limit is at it
    secondary_iterations: int  # [-] iterations at most once every position holds
    secondary_max_step: float  # [rad] largest joint change of the orientation step
    secondary_damping: float  # [-] damping of the orientation solve
    secondary_tolerance: float  # [rad] an orientation step smaller than this ends the frame
    active_set_passes: int  # [-] damped solves per step at most


def no_posture(q0: np.ndarray, n_fingers: int) -> PostureTask:
    """The posture term of a frame without one: weight 0 (the kernel then skips it), q0 as the unread posture."""
    return PostureTask(q0, np.zeros(n_fingers))


def lower(
    tree: KinematicTree,
    fingers: FingerJoints,
    frame: HandFrame,
    limits: JointLimits,
    q0: np.ndarray,
    positions: FingertipPositions,
    coupling: ThumbCoupling,
    orientations: FingertipOrientations,
    posture: PostureTask,
) -> IKProblem:
    """The terms as the kernel takes them: float arrays C-contiguous and writable, the mask bool, the scalars
    Python floats and ints (each another type would be another compiled signature, compiled mid-run). A term
    already so is taken as it is: this runs every IK frame, and a term rebuilt costs ~1 µs."""
    if type(limits.frame_step) is not float:
        limits = JointLimits(limits.lower, limits.upper, float(limits.frame_step))
    active, base, weight = positions
    if not (is_kernel_array(active, np.bool_) and is_kernel_array(base) and is_kernel_array(weight)):
        positions = FingertipPositions(np.array(active, dtype=np.bool_), kernel_array(base), kernel_array(weight))
    if not (is_kernel_array(coupling.coupling) and type(coupling.thumb) is int):
        coupling = ThumbCoupling(kernel_array(coupling.coupling), int(coupling.thumb))
    if not (is_kernel_array(orientations.rotation) and type(orientations.weight) is float):
        orientations = FingertipOrientations(kernel_array(orientations.rotation), float(orientations.weight))
    if not (is_kernel_array(posture.posture) and is_kernel_array(posture.weight)):
        posture = PostureTask(kernel_array(posture.posture), kernel_array(posture.weight))
    return IKProblem(tree, fingers, frame, limits, kernel_array(q0), positions, coupling, orientations, posture)
