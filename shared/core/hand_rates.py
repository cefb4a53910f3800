"""Per-hand mapping rates: a hand mapped at most N frames a second, below the source's rate.

One setting for every process that needs it, `HANDMAP_HAND_RATES` ("allegro=1000,dlr_hit2=250", hand names
as in the hands' configs): each mapper takes its own hand's rate from it, the metrics logger the rate it judges
that hand's commands by. `handmap run/up --hand-rate HAND=HZ` sets it; a hand not in it maps every frame.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from shared.core.errors import ParameterError

HAND_RATES_ENV = "HANDMAP_HAND_RATES"


def parse_rate(item: str, where: str) -> tuple[str, float]:
    """`HAND=HZ` as (hand, rate [Hz]); a clear error naming `where` the item came from."""
    hand, sep, value = item.rpartition("=")  # a hand folder's path may hold "=", a rate never does
    hand = hand.strip()
    if not sep or not hand:
        raise ParameterError(f"{where} {item!r}: expected HAND=HZ, e.g. dlr_hit2=250")
    try:
        rate = float(value)
    except ValueError:
        raise ParameterError(f"{where} {item!r}: {value!r} is not a number of Hz") from None
    return hand, checked_rate(rate, f"{where} {item!r}")


def checked_rate(rate: float, where: str) -> float:
    """`rate` [Hz] if it is a positive finite number, else an error naming `where` it came from."""
    if not (math.isfinite(rate) and rate > 0):
        raise ParameterError(f"{where}: the rate must be a positive number of Hz")
    return rate


def parse_hand_rates(items: Iterable[str], where: str = HAND_RATES_ENV) -> dict[str, float]:
    """`HAND=HZ` items (empty ones skipped) as {hand: rate [Hz]}; a hand given twice is an error."""
    rates: dict[str, float] = {}
    for item in items:
        if not item.strip():
            continue
        hand, rate = parse_rate(item, where)
        if hand in rates:
            raise ParameterError(f"{where}: hand {hand!r} is given two rates")
        rates[hand] = rate
    return rates


def hand_rates_from(environ: Mapping[str, str]) -> dict[str, float]:
    """The rates in `HANDMAP_HAND_RATES` (comma-separated `HAND=HZ`)."""
    return parse_hand_rates(environ.get(HAND_RATES_ENV, "").split(","))


def format_hand_rates(rates: Mapping[str, float]) -> str:
    """{hand: rate} as the variable's value (floats written so that they read back exactly)."""
    return ",".join(f"{hand}={rate!r}" for hand, rate in rates.items())
