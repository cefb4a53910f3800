"""`--hand [SIDE=]HAND` and `--mirror` on `handmap run` and `handmap up`: each target hand with its side, and the
primary hand (PH) each one follows, checked before anything starts.

A target hand is left or right (hand.toml `side`, default right). `--hand left=./shadow_left` says which side
the hand is meant for; `--hand ./shadow_left` lets the hand's hand.toml say it. A session has a PH per side it
needs: each target hand follows the PH of its own side (a right robot hand the person's right hand, on ph/joints;
a left one the left, on ph/left/joints), so the sides a session has are its hands' sides. The glove emulator
plays both; a keypoint input gives the sides it tracks, and a hand whose side the input does not give is refused.

`--mirror` asks for one PH for every hand instead: the right one (a keypoint input's only side, where it gives
one), the hands of the other side driven by its motion seen in a mirror, mapped through the PH's mirror twin
(`paradigmatic_left`, `shared.models.hands.registry.primary_for_side`). That is how a left robot hand followed the
one PH before there were two sides, and it is the only way a hand follows the other side's PH: driving a right
robot hand from a left PH is refused unless asked for so.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import NamedTuple

from shared.core.errors import HandmapError
from shared.core.sides import SIDES

MIRROR_SIDE = "right"  # the one PH that `--mirror` drives every hand from, where the input gives it
HAND_HELP = (
    "target hand, by name or folder, optionally with its side: right=allegro, left=./shadow_left (repeatable; "
    "without a side, the one its hand.toml gives)"
)
MIRROR_HELP = (
    "drive every target hand from one primary hand, the right (a keypoint input's only side), the other side's "
    "hands from its motion mirrored; without it each hand follows the primary hand of its own side"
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


def check_hand_sides(items: list[str] | None) -> tuple[list[str] | None, dict[str, str]]:
    """The hands' locations (the `--hand` values without their sides, None where none was given) and each
    hand's side by hand.toml name; `HandmapError` naming the option for a side the hand is not."""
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
        locations.append(choice.location)
        sides[config.name] = config.side
    return locations, sides


def follow_sides(hand_sides: dict[str, str], mirror: bool, input_sides: tuple[str, ...] = SIDES) -> dict[str, str]:
    """The PH side each hand (by name, its own side given) follows: its own side, or with `mirror` the one PH
    (`MIRROR_SIDE` if the input gives it, else the input's side). `input_sides`: the PH sides the input can give
    (the glove emulator: both). `HandmapError` for a hand whose side the input does not give, without `mirror`."""
    if mirror:
        one = MIRROR_SIDE if MIRROR_SIDE in input_sides else input_sides[0]
        return {hand: one for hand in hand_sides}
    for hand, side in hand_sides.items():
        if side not in input_sides:
            (given,) = input_sides
            raise HandmapError(
                f"--hand {hand}: {hand} is a {side} hand, and the input gives only the person's {given} hand: it "
                f"would follow a {given} hand's motion mirrored. Give --mirror to run it so, or a {given} target hand"
            )
    return dict(hand_sides)


def session_sides(follows: dict[str, str]) -> tuple[str, ...]:
    """The PH sides a session needs, in the order left, right (the right alone where no hand is given: the
    compose file's default hands are right hands)."""
    return tuple(side for side in SIDES if side in follows.values()) or ("right",)


def scenario_option(items: list[str] | None) -> str | None:
    """Repeated `--scenario` values (`tip_to_tip`, or `right=tip_to_tip` and `left=open_close`) as the one
    setting the services read (HANDMAP_SCENARIO, a control's START: `shared.core.sides.per_side`); None: none."""
    return None if not items else ",".join(items)


def scenarios_by_side(option: str | None) -> dict[str, str]:
    """{side: scenario} of a `scenario_option` (tip_to_tip where a side has none); `HandmapError` naming an
    unknown scenario."""
    from shared.core.sides import per_side
    from shared.models.human.motions import MOTIONS

    chosen = per_side(option or "", "--scenario", "tip_to_tip")
    for side, name in chosen.items():
        if name not in MOTIONS:
            raise HandmapError(f"--scenario {option!r}: {name!r} ({side}) is not one of {', '.join(MOTIONS)}")
    return chosen
