"""Grasp feedback, the one rule: a primary-hand finger stops where it is once a target-hand finger it drives
touches the scenario's object, as a human's finger stops on a real one.

The source node applies it to what the simulators report, live and in the lock-step evaluation alike. TH fingers
are matched to the PH fingers that drive them through the TH's hand config (`finger.source`), so a TH finger
named differently from its PH finger still stops the right one.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from shared.hands import HandConfig, HandKinematics
from shared.messages import HandState


def object_touches(state: HandState, target: HandConfig) -> set[str]:
    """The TH fingers of `state` touching something other than a finger of their own hand (the object) [names]."""
    fingers = set(target.finger_names)
    return {f.finger for f in state.fingers if f.finger in fingers and any(t not in fingers for t in f.touching)}


class GraspHold:
    """Which PH fingers are stopped, and at which joint values [rad]."""

    def __init__(self, primary: HandKinematics, stopping: Iterable[str] | None = None):
        """`stopping`: the PH fingers that may stop (None: all of them)."""
        names = primary.fingers if stopping is None else tuple(stopping)
        self._cols = {f: primary.finger_joint_index[f] for f in names}
        self.held: dict[str, np.ndarray] = {}  # PH finger -> its joint values when it stopped [rad]

    def apply(self, q_primary: np.ndarray) -> np.ndarray:
        """The PH frame with every stopped finger at its held values (`q_primary` itself when none is)."""
        if not self.held:
            return q_primary
        q = np.array(q_primary, dtype=float)
        for finger, values in self.held.items():
            q[self._cols[finger]] = values
        return q

    def update(self, touching: Iterable[str], q_primary: np.ndarray) -> list[str]:
        """Stop the PH fingers among `touching` at their values in `q_primary` (the last frame sent, the one whose
        command made the contact); returns the fingers newly stopped. A stopped finger stays stopped."""
        new = [f for f in touching if f in self._cols and f not in self.held]
        for finger in new:
            self.held[finger] = np.array(q_primary[self._cols[finger]], dtype=float)
        return new

    def reset(self) -> None:
        self.held.clear()
