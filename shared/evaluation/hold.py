"""Grasp feedback: a primary-hand finger stops where it is once its target-hand finger touches the object.

This is the rule the glove emulator applies in the sphere and cylinder scenarios (a human's finger stops on a real
object); it lives here as a small object with no transport so the lock-step evaluation and a service can share it.
TH fingers are matched to the PH fingers that drive them through the hand config (`finger.source`), so a TH
finger named differently from its PH finger still holds the right one.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from shared.hands import HandKinematics
from shared.simulation import SimulatedHand


def object_contacts(sim: SimulatedHand) -> set[str]:
    """TH fingers (any link of them) in contact with a body other than the hand: the scenario's objects."""
    return {contact.finger for contact in sim.contacts()}


class FingerHold:
    """Which PH fingers are frozen, and at which joint values [rad], because their TH finger touched the object."""

    def __init__(self, primary: HandKinematics, target: HandKinematics, stopping: Iterable[str]):
        """`stopping`: the TH fingers whose touch stops their PH finger (the others never stop)."""
        self._cols = {f: primary.finger_joint_index[target.config.finger(f).source] for f in stopping}
        self.held: dict[str, np.ndarray] = {}  # TH finger -> PH joint values of its source finger [rad]

    def apply(self, q_primary: np.ndarray) -> np.ndarray:
        """The PH frame with every held finger replaced by its held joint values (a copy)."""
        q = np.array(q_primary, dtype=float)
        for finger, values in self.held.items():
            q[self._cols[finger]] = values
        return q

    def update(self, touching: Iterable[str], q_primary: np.ndarray) -> list[str]:
        """Hold the stopping fingers among `touching` at their values in `q_primary` (the frame whose command made
        the contact); returns the fingers newly held. A held finger stays held."""
        new = [f for f in touching if f in self._cols and f not in self.held]
        for finger in new:
            self.held[finger] = np.array(q_primary[self._cols[finger]], dtype=float)
        return new
