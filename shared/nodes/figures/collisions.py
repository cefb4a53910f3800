"""Per hand, what self-collision did in a session: how often the mapper's collision step changed a command and by
how much, how close the checked link pairs came (from `MappingInfo`), and the simulator's self-contacts (from
`HandState`: links of the hand in contact with each other, a pinch's pair not among them).

The mapper's figures cover every mapping info of the session (cheap sums, no kinematics); the simulator's every
state message.
"""

from __future__ import annotations

import math

from shared.wire.messages import HandState, MappingInfo


class CollisionFigures:
    """One hand's self-collision figures, in constant memory."""

    def __init__(self) -> None:
        self.checked = 0  # mapping infos of frames the collision step ran on
        self.changed = 0  # of them, the frames whose command it changed
        self.largest_change_rad = 0.0
        self.closest_m = math.inf  # the closest approach of a checked pair at a command (inf: none in range)
        self.states = 0
        self.states_in_contact = 0  # states with at least one self-contact
        self.most_contacts = 0  # the most link pairs in contact in one state
        self.deepest_m = 0.0
        self.contact_pairs: dict[str, int] = {}  # "link_a–link_b" -> states it was in contact in

    def add_info(self, info: MappingInfo) -> None:
        if not info.collision_step:
            return
        self.checked += 1
        if info.collision_changed:
            self.changed += 1
            self.largest_change_rad = max(self.largest_change_rad, info.collision_change_rad)
        if info.HasField("collision_closest_m"):
            self.closest_m = min(self.closest_m, info.collision_closest_m)

    def add_state(self, state: HandState) -> None:
        self.states += 1
        contacts = state.self_contacts
        if not contacts:
            return
        self.states_in_contact += 1
        self.most_contacts = max(self.most_contacts, len(contacts))
        for c in contacts:
            self.deepest_m = max(self.deepest_m, c.depth_m)
            pair = f"{c.link_a}–{c.link_b}"
            self.contact_pairs[pair] = self.contact_pairs.get(pair, 0) + 1

    def summary(self) -> dict:
        """The summary.json block (`mapper` null without collision-step infos, `sim` null without states)."""
        mapper = None
        if self.checked:
            mapper = {
                "commands": self.checked,
                "changed_percent": 100.0 * self.changed / self.checked,
                "largest_change_rad": self.largest_change_rad,
                # null: no checked pair came within the range the step looks at
                "closest_mm": self.closest_m * 1e3 if math.isfinite(self.closest_m) else None,
            }
        sim = None
        if self.states:
            sim = {
                "states": self.states,
                "in_contact_percent": 100.0 * self.states_in_contact / self.states,
                "most_contacts": self.most_contacts,
                "deepest_mm": self.deepest_m * 1e3,
                "pairs": dict(sorted(self.contact_pairs.items(), key=lambda item: -item[1])),
            }
        return {"mapper": mapper, "sim": sim}
