"""Grasp feedback, the one rule: a primary-hand finger stops where it is once a target-hand finger it drives
touches the scenario's object, as a human's finger stops on a real one.

The sphere is grasped by the whole hand, each finger stopping on its own touch. The thin cylinder is pinched: the
thumb and the index stop together, once both touch it. A thumb that comes to rest against the rod first (the
distance mapping moves the TH thumb straight to its Cartesian target) keeps pressing while the index closes, as
a person's would; stopped on its own, the PH thumb would hold the PH tips apart, and the pinch would never reach
the Cartesian phase it is there to test.

The source node applies it to what the simulators report, live and in the lock-step evaluation alike. TH fingers
are matched to the PH fingers that drive them through the TH's hand config (`finger.source`), so a TH finger
named differently from its PH finger still stops the right one.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from shared.models.hands import HandKinematics


class GraspRule(NamedTuple):
    """stopping: the PH fingers that may stop (None: all of them); together: they stop at once, when all touch."""

    stopping: tuple[str, ...] | None = None
    together: bool = False


GRASP_RULES = {"sphere": GraspRule(), "cylinder": GraspRule(("thumb", "index"), together=True)}


class GraspHold:
    """Which PH fingers are stopped, and at which joint values [rad]."""

    def __init__(self, primary: HandKinematics, rule: GraspRule | None = None):
        rule = rule or GraspRule()
        names = primary.fingers if rule.stopping is None else rule.stopping
        self._cols = {f: primary.finger_joint_index[f] for f in names}
        self.together = rule.together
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
        touching = set(touching)
        if self.together and not set(self._cols) <= touching:
            return []
        new = [f for f in self._cols if f in touching and f not in self.held]
        for finger in new:
            self.held[finger] = np.array(q_primary[self._cols[finger]], dtype=float)
        return new

    def reset(self) -> None:
        self.held.clear()
