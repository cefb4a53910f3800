"""Link chains of a hand at a joint vector, for line drawings: each finger's joint origins base to tip, and the palm.

Computed with the hand's own kinematics (coupled joints follow their drivers, as in the simulator) and
expressed in the hand frame, so drawings of different hands share their axes (x knuckle row, y towards the fingers,
z out of the palm).
"""

from __future__ import annotations

import numpy as np

from shared.models.hands import HandKinematics


def finger_chains(hand: HandKinematics, q: np.ndarray) -> dict[str, np.ndarray]:
    """Finger name -> (n, 3) points [m], hand frame: the finger's joint origins in order, then its fingertip."""
    frame = hand.config.frame
    return {f: (hand.chain_points(q, f) - frame.origin) @ frame.rotation for f in hand.fingers}


def palm_outline(chains: dict[str, np.ndarray]) -> np.ndarray:
    """(m, 3) closed polyline [m] through every finger's first joint: the palm, roughly."""
    bases = [c[0] for c in chains.values()]
    # Order the bases around the palm centre so the outline does not cross itself.
    centre = np.mean(bases, axis=0)
    angles = [np.arctan2(b[1] - centre[1], b[0] - centre[0]) for b in bases]
    ring = [bases[i] for i in np.argsort(angles)]
    return np.array([*ring, ring[0]])
