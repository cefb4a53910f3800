"""The mapper's last step: a command whose fingers would go through each other or the palm, changed as little as
keeps them `collision_margin` apart (`collision_kernel.clear_pairs`), the pinch kept.

A command that comes within the margin of nothing is returned as it came, the same array: the step then costs
one forward-kinematics pass and a broad phase over the pairs. Where a finger is meant to meet the thumb (its
gain k ≥ `collision_kernel.RELEASE_K`) the thumb's and the finger's distal links are no constraint: they are to
touch; below it they may overlap less the smaller k is, none at k = 0 (a released pinch cleared as k fades).
"""

from __future__ import annotations

import math

import numpy as np

from shared.algorithms.mapping import collision_kernel
from shared.models.hands import HandKinematics
from shared.models.hands.collision import CollisionModel, build_collision_model
from shared.models.hands.tree import kernel_array, kinematic_tree

BAND = 0.003  # [m] pairs within margin + this are constraints while a frame is corrected
ROUNDS = 6  # linearize-and-solve rounds per frame at most (a frame's overlap clears in one or two; a deep one in 5)
MAX_ROWS = 32  # constraints per round at most: bounds a frame's cost
PINCH_WEIGHT = 100.0  # [-] a finger's joints weigh 1 + this × its gain k in the change: at a pinch the fingers
# in the way of the pinching pair give way (10× as far), the pinch stays
PINCH_TIP_WEIGHT = 1e5  # [1/m²] with a pinch (a finger's k > 0), the change also costs k × this × the square of
# how far it moves the finger's tip relative to the thumb's: 1 mm of a pinch opened as much as a free joint's
# 1 rad, so the thumb follows a pinching finger that has to give way, and the pinch stays closed
CLOSEST_RANGE = 0.01  # [m] `closest` measures the pairs this close at most: what a session's figures need to see


class CollisionStep:
    """Keeps a hand's commands clear of self-collision. Not thread-safe: it reuses its buffers."""

    def __init__(self, hand: HandKinematics, margin: float, model: CollisionModel | None = None):
        self.hand = hand
        self.margin = float(margin)
        self.model = build_collision_model(hand) if model is None else model
        self.tree = kinematic_tree(hand)
        n_joints, nq = len(self.tree.joints.parent), hand.nq
        finger_of_joint = np.zeros(nq, dtype=np.int64)  # the finger (hand order) each actuated joint moves
        for f, name in enumerate(hand.fingers):
            finger_of_joint[hand.finger_joint_index[name]] = f
        # what every call passes first, in one tuple (a Numba call's cost grows with its arguments: unpack once)
        self._static = (*self.tree.joints, *self.model.arrays, finger_of_joint, PINCH_WEIGHT,
                        self.tree.tips.joint, self.tree.tips.position, hand.fingers.index("thumb"),
                        PINCH_TIP_WEIGHT)  # fmt: skip
        self._buffers = (
            np.empty(nq),  # the corrected command, before the kernel clips it into the call's new array
            np.empty((2, nq)),  # the box the command is kept in
            np.empty((n_joints, 3, 3)),
            np.empty((n_joints, 3)),
            np.empty((len(self.model.shapes), 9)),
            np.empty((MAX_ROWS, nq)),
            np.empty(MAX_ROWS),
            np.empty(MAX_ROWS + 2 * nq),
            np.empty(nq),
            np.empty(nq),
            np.empty(nq),
            np.empty(nq),
            np.empty((3, 3)),
            np.empty((2, nq, nq)),  # with a pinch: its metric's Cholesky factor and inverse
            np.empty((MAX_ROWS + 2 * nq, nq)),  # with a pinch: the constraints, the bounds too, in its metric
            np.empty(MAX_ROWS + 2 * nq),
            np.empty((2, MAX_ROWS + 2 * nq)),
            np.empty(nq),
        )
        n_fingers = len(hand.fingers)
        # the constraints' distances, and the kernel's cache of the last call's (see `clear_pairs`)
        self._cache = (
            np.empty(MAX_ROWS),
            np.empty((MAX_ROWS, nq)),
            np.empty(MAX_ROWS),
            np.empty(nq),
            np.empty(n_fingers),
            np.full(1, -1, dtype=np.int64),
        )
        self.last_rounds = 0  # of the last call: 0 untouched, > 0 cleared, < 0 see `collision_kernel.clear_pairs`
        self.last_change = 0.0  # [rad] of the last call: the largest joint change it made

    def __call__(
        self,
        q: np.ndarray,
        k: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        previous: np.ndarray | None = None,
        trust: float = math.inf,
        mapped_trust: float | None = None,
    ) -> np.ndarray:
        """q (nq,) [rad] cleared of the checked pairs within [lower, upper] (k (F,) the gains: a finger with k > 0
        may touch the thumb with its distal link); `q` itself where no pair is within the margin. `previous`, the
        previous command (clear, inside the bounds), is the fall-back where the linearized rounds cannot clear a
        deep overlap: the command then stops on the way from it where the pairs are clear; with it, no joint
        moves further than `trust` [rad] from it, or than q already is (the box the kernel builds: not numpy's
        four passes over the joints in every frame, where most frames need no box); the joints of fingers with
        k = 0 no further than `mapped_trust` (None: `trust`)."""
        q = kernel_array(q)
        out = np.empty(len(q))
        rounds, change = collision_kernel.clear_pairs(
            *self._static,
            kernel_array(k),
            q,
            kernel_array(lower),
            kernel_array(upper),
            float(trust),
            float(trust if mapped_trust is None else mapped_trust),
            self.margin,
            BAND,
            ROUNDS,
            q if previous is None else kernel_array(previous),
            previous is not None,
            self._buffers[0],
            out,  # exactly inside the box: a rounding's worth outside (-1e-34 below a limit of 0) is what the
            # node's last gate, an exact comparison, would reject
            *self._buffers[1:],
            *self._cache,
        )
        self.last_rounds = rounds
        self.last_change = change
        return q if rounds == 0 else out

    def closest(self, q: np.ndarray, k: np.ndarray) -> float:
        """The closest approach [m] of the checked pairs at q (gains k (F,): a pinch's pair is not checked where its
        finger's k ≥ RELEASE_K, below it less its allowed overlap), negative where they overlap; +inf where none is
        within CLOSEST_RANGE."""
        o_rot, o_pos, bounds, rows, rhs = self._buffers[2:7]
        return float(
            collision_kernel.closest_distance(
                *self.tree.joints, *self.model.arrays, kernel_array(k), kernel_array(q), CLOSEST_RANGE,
                o_rot, o_pos, bounds, rows, rhs, self._cache[0], self._buffers[12],
            )
        )  # fmt: skip
