"""What the target hands touch besides themselves (the scenario's object), from the simulators' states alone: the
summary's `object_contacts` block, which says whether a grasp happened and with which fingers.

- `object_touches`: the TH fingers of a state touching something other than a finger of their own hand — the one
  definition of "touching the object", for the glove emulator's grasp feedback, the evaluation and this block.
- `ObjectContacts`, per target hand: per finger, the states in which it touches the object and the first one's
  time [s from the hand's first state]; `most_at_once`, the largest set of fingers touching it in one state (the
  grasp, if every finger it needs is in it); `states`, the states seen.

Constant memory: counts, first times and one set per hand.
"""

from __future__ import annotations

from collections.abc import Callable

from shared.core.errors import HandmapError
from shared.models.hands import HandConfig, HandKinematics
from shared.wire.messages import HandState


def object_touches(state: HandState, target: HandConfig) -> set[str]:
    """The TH fingers of `state` touching something other than a finger of their own hand (the object) [names]."""
    fingers = set(target.finger_names)
    return {f.finger for f in state.fingers if f.finger in fingers and any(t not in fingers for t in f.touching)}


class _HandContacts:
    def __init__(self, target: HandConfig, first_s: float):
        self.target = target
        self.first_s = first_s  # [s] simulation time of the hand's first state
        self.states = 0
        self.touching: dict[str, int] = {}  # finger -> states touching the object
        self.first_touch_s: dict[str, float] = {}  # finger -> [s from the first state]
        self.most_at_once: set[str] = set()

    def add(self, state: HandState) -> None:
        self.states += 1
        touches = object_touches(state, self.target)
        for finger in touches:
            self.touching[finger] = self.touching.get(finger, 0) + 1
            self.first_touch_s.setdefault(finger, state.sim_time_s - self.first_s)
        if len(touches) > len(self.most_at_once):
            self.most_at_once = touches

    def figures(self) -> dict:
        order = self.target.finger_names
        return {
            "states": self.states,
            "fingers": {
                f: {"states": self.touching[f], "first_s": self.first_touch_s[f]} for f in order if f in self.touching
            },
            "most_at_once": [f for f in order if f in self.most_at_once],
        }


class ObjectContacts:
    """`add(state)` per simulator state; `figures()` the `object_contacts` block, per hand that reported."""

    def __init__(self, load_hand: Callable[[str], HandKinematics]):
        self.load_hand = load_hand
        self.hands: dict[str, _HandContacts | None] = {}  # None: a hand this machine cannot load

    def add(self, state: HandState) -> None:
        if state.hand not in self.hands:
            try:
                self.hands[state.hand] = _HandContacts(self.load_hand(state.hand).config, state.sim_time_s)
            except HandmapError:  # a hand the logger cannot load: its other figures say so; nothing to judge
                self.hands[state.hand] = None
        hand = self.hands[state.hand]
        if hand is not None:
            hand.add(state)

    def figures(self) -> dict[str, dict]:
        return {name: hand.figures() for name, hand in sorted(self.hands.items()) if hand is not None}
