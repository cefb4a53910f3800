"""A hand's side and the mirror between the two sides.

A left hand's hand frame is its right twin's seen in a mirror through the y–z plane (hands/README.md, "The hand
frame"): x runs along the knuckle row from the index towards the little finger, y from the wrist towards the
fingers, z = x × y out of the palm. The frame stays right-handed and the fingers flex towards +z on both sides;
what differs is that a left hand's coordinates are its right twin's with x negated. So one mirror, x → −x, takes
any point, motion or Jacobian row of one side to the other.
"""

from __future__ import annotations

import numpy as np

from shared.core.errors import ParameterError

SIDES = ("left", "right")
MIRROR_X = np.diag([-1.0, 1.0, 1.0])  # left <-> right in hand-frame coordinates
MIRROR_X.setflags(write=False)


def check_side(side: str) -> str:
    """`side` if it is "left" or "right", else `ParameterError`."""
    if side not in SIDES:
        raise ParameterError(f"side {side!r}: expected 'left' or 'right'")
    return side


def other_side(side: str) -> str:
    return "left" if check_side(side) == "right" else "right"


def as_right(side: str) -> np.ndarray | None:
    """(3,) the factors taking a hand's hand-frame coordinates to its right twin's (x negated on a left hand; its
    own inverse), or None on a right hand, where there is nothing to do."""
    return np.array([-1.0, 1.0, 1.0]) if check_side(side) == "left" else None
