"""`--hand [SIDE=]HAND` and `--mirror` on `handmap run` and `handmap up`: each target hand with its side, checked
before anything starts.

A target hand is left or right (hand.toml `side`, default right). `--hand left=./shadow_left` says which side
the hand is meant for; `--hand ./shadow_left` lets the hand's hand.toml say it. The session graph has one primary
hand, the right one (`paradigmatic`; a person's left hand, `--input-side left`, drives it mirrored), so a left
target would be driven by a right hand's motion seen in a mirror: that is refused unless `--mirror` asks for it,
and then the left hand's mapper maps the right PH's joint angles through the PH's mirror twin
(`paradigmatic_left`, `shared.models.hands.registry.primary_for_side`).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import NamedTuple

from shared.core.errors import HandmapError
from shared.core.sides import SIDES

GRAPH_PRIMARY_SIDE = "right"  # the side of the session graph's one PH stream
HAND_HELP = (
    "target hand, by name or folder, optionally with its side: right=allegro, left=./shadow_left (repeatable; "
    "without a side, the one its hand.toml gives)"
)
MIRROR_HELP = (
    "drive target hands of the other side than the primary hand's (the right) from its motion mirrored; "
    "without it such a hand is refused"
)


class HandChoice(NamedTuple):
    """One `--hand` option: where the hand is (name or folder) and the side it was given for (None: not said)."""

    location: str
    side: str | None


def add_mirror_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mirror", action="store_true", help=MIRROR_HELP)


def parse_hand_option(item: str) -> HandChoice:
    """`[SIDE=]HAND`; a value that names an existing path is a path even with a `=` in it."""
    side, sep, location = item.partition("=")
    if not sep or Path(item).exists():
        return HandChoice(item, None)
    if side not in SIDES:
        raise HandmapError(f"--hand {item}: {side!r} is not a side; expected left=HAND or right=HAND, or HAND alone")
    if not location:
        raise HandmapError(f"--hand {item}: no hand after {side}=")
    return HandChoice(location, side)


def check_hand_sides(items: list[str] | None, mirror: bool) -> tuple[list[str] | None, dict[str, str]]:
    """The hands' locations (the `--hand` values without their sides, None where none was given) and each
    hand's side by hand.toml name; `HandmapError` naming the option for a side the hand is not, or for a hand of
    the other side than the graph's primary without `mirror`."""
    from shared.models.hands.registry import load_config

    if items is None:
        return None, {}
    locations, sides = [], {}
    for item in items:
        choice = parse_hand_option(item)
        config = load_config(choice.location)
        if choice.side is not None and choice.side != config.side:
            raise HandmapError(
                f"--hand {item}: {config.name} is a {config.side} hand ({config.folder / 'hand.toml'}: side = "
                f'"{config.side}"); give it as {config.side}={choice.location}, or a {choice.side} hand'
            )
        if config.side != GRAPH_PRIMARY_SIDE and not mirror:
            raise HandmapError(
                f"--hand {item}: {config.name} is a {config.side} hand, and the session's primary hand is the "
                f"{GRAPH_PRIMARY_SIDE} one: it would follow a {GRAPH_PRIMARY_SIDE} hand's motion mirrored. Give "
                f"--mirror to run it so, or a {GRAPH_PRIMARY_SIDE} target hand"
            )
        locations.append(choice.location)
        sides[config.name] = config.side
    return locations, sides
