"""A hand's side and the mirror between the two sides.

A left hand's hand frame is its right twin's seen in a mirror through the y–z plane (hands/README.md, "The hand
frame"): x runs along the knuckle row from the index towards the little finger, y from the wrist towards the
fingers, z = x × y out of the palm. The frame stays right-handed and the fingers flex towards +z on both sides;
what differs is that a left hand's coordinates are its right twin's with x negated. So one mirror, x → −x, takes
any point, motion or Jacobian row of one side to the other.
"""

from __future__ import annotations

from collections.abc import Mapping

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


# The PH side each target hand follows, for every process that needs it ("allegro=right,shadow_left=left", hand
# names as in the hands' configs): each mapper subscribes to its side's PH frames, the glove emulator holds the
# side's PH fingers by that hand's touches, the simulator places its object for that side's scenario. `handmap
# run/up` set it from `--hand SIDE=HAND` and `--mirror`; a hand not in it follows the PH of its own side.
HAND_SIDES_ENV = "HANDMAP_HAND_SIDES"


def parse_hand_sides(value: str, where: str = HAND_SIDES_ENV) -> dict[str, str]:
    """`HAND=SIDE` items, comma-separated (empty ones skipped), as {hand: side}; a clear error naming `where`."""
    sides: dict[str, str] = {}
    for item in value.split(","):
        if not item.strip():
            continue
        hand, sep, side = item.rpartition("=")  # a hand folder's path may hold "=", a side never does
        hand, side = hand.strip(), side.strip()
        if not sep or not hand or side not in SIDES:
            raise ParameterError(f"{where} {item!r}: expected HAND=SIDE, SIDE left or right, e.g. allegro=right")
        if sides.setdefault(hand, side) != side:
            raise ParameterError(f"{where}: hand {hand!r} is given two sides")
    return sides


def hand_sides_from(environ: Mapping[str, str]) -> dict[str, str]:
    """The sides in `HANDMAP_HAND_SIDES`."""
    return parse_hand_sides(environ.get(HAND_SIDES_ENV, ""))


def format_hand_sides(sides: Mapping[str, str]) -> str:
    return ",".join(f"{hand}={side}" for hand, side in sides.items())


def per_side(value: str, what: str, default: str) -> dict[str, str]:
    """A setting for both sides or for each: `NAME` (both sides), `right=NAME,left=NAME` (each), or a mix
    (`NAME,left=OTHER`: the right NAME); a side not given gets `default`. {side: value} for both sides, or a
    `ParameterError` naming `what` for an unknown side or a side given twice."""
    given: dict[str, str] = {}
    both: str | None = None
    for item in value.split(","):
        item = item.strip()
        if not item:
            continue
        side, sep, name = item.partition("=")
        if not sep:
            if both is not None and both != item:
                raise ParameterError(f"{what} {value!r}: {both!r} and {item!r} for both sides; give one, or SIDE=NAME")
            both = item
            continue
        if side not in SIDES or not name:
            raise ParameterError(f"{what} {item!r}: expected NAME or SIDE=NAME, SIDE left or right")
        if given.setdefault(side, name) != name:
            raise ParameterError(f"{what} {value!r}: the {side} side is given twice")
    return {side: given.get(side, both if both is not None else default) for side in SIDES}


def sides_of(value: str) -> tuple[str, ...]:
    """`right`, `left` or both, comma-separated (HANDMAP_SIDES, the source's `--sides`), as a tuple in the order
    left, right; `ParameterError` for anything else."""
    items = {item.strip() for item in value.split(",") if item.strip()}
    if not items or not items <= set(SIDES):
        raise ParameterError(f"{value!r}: expected right, left or left,right")
    return tuple(side for side in SIDES if side in items)
