"""Primary-hand motions: deterministic functions of time [s] → PH joint vector [rad].

The glove emulator plays them and the evaluation and benchmarks map them. Contact poses are found by PH inverse
kinematics, so in the tip-to-tip and pinch motions the PH thumb and finger tips really meet (to < 0.01 mm).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from shared.cache import cache_dir, model_digest, write_atomically
from shared.errors import ParameterError
from shared.hands import HandKinematics, load_hand

log = logging.getLogger("handmap.motions")
CONTACT_FORMAT_VERSION = 1  # bump when how contact poses are solved changes

OPPOSING = ("index", "middle", "ring", "little")
APPROACH, HOLD, RELEASE = 1.5, 0.5, 1.5  # [s] each tip-to-tip contact: in, held, out


@dataclass(frozen=True)
class Motion:
    name: str
    duration: float  # [s]; the motion holds its last pose afterwards (periodic ones repeat)
    at: Callable[[float], np.ndarray]  # t [s] -> q (nq,) [rad], within the PH limits

    def __call__(self, t: float) -> np.ndarray:
        return self.at(t)


def ease(x: float) -> float:
    """0 → 1 with zero slope at both ends."""
    x = min(max(x, 0.0), 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * x)


def open_pose(hand: HandKinematics) -> np.ndarray:
    """A relaxed open hand: fingers slightly flexed, the thumb a little in front of the palm."""
    q = hand.clamp(np.zeros(hand.nq))
    names = hand.joint_names
    for i, name in enumerate(names):
        if name.endswith(("_mcp", "_pip")) and not name.startswith("thumb"):
            q[i] = 0.15
        elif name == "thumb_cmc_flex":
            q[i] = 0.3
        elif name == "thumb_cmc_rot":
            q[i] = -0.2
    return hand.clamp(q)


@cache
def contact_pose(hand_name: str, finger: str) -> tuple[float, ...]:
    """A natural PH pose in which the thumb tip touches `finger`'s tip (least squares, deterministic).

    Solved once per hand model and cached with the workspaces (shared/cache.py): the solve takes ~0.1 s a finger,
    which a restarted glove emulator would otherwise spend before its first frame.
    """
    hand = load_hand(hand_name)
    key = model_digest((hand,), f"contact:{finger}:v{CONTACT_FORMAT_VERSION}".encode()).hexdigest()[:32]
    path = cache_dir() / "motions" / f"{hand.name}--{finger}--{key}.json"
    try:
        q = json.loads(path.read_text())
        if len(q) == hand.nq and all(isinstance(v, float) for v in q):
            return tuple(q)
    except (OSError, ValueError):
        pass
    q = _solve_contact_pose(hand, finger)
    try:
        write_atomically(path, json.dumps(q).encode())  # floats round-trip exactly through JSON
    except OSError as exc:
        log.warning("cannot write the contact pose cache %s (%s); continuing without it", path, exc)
    return q


def _solve_contact_pose(hand: HandKinematics, finger: str) -> tuple[float, ...]:
    from scipy.optimize import least_squares  # (its import alone takes 0.3 s: only when solving)

    q_open = open_pose(hand)
    idx = np.concatenate([hand.finger_joint_index["thumb"], hand.finger_joint_index[finger]])
    row = hand.fingers.index(finger)
    thumb = hand.fingers.index("thumb")
    lo, hi = hand.lower[idx], hand.upper[idx]
    natural = np.clip(q_open[idx] + 0.5 * (hi - lo) * 0.5, lo, hi)

    def gap(x: np.ndarray, reg: float) -> np.ndarray:
        q = q_open.copy()
        q[idx] = x
        tips = hand.tip_positions(q)
        return np.concatenate([tips[thumb] - tips[row], reg * (x - natural)])

    best = None
    for seed in range(6):
        start = natural if seed == 0 else np.random.default_rng(seed).uniform(lo, hi)
        rough = least_squares(gap, start, bounds=(lo, hi), args=(0.01,))
        fine = least_squares(gap, rough.x, bounds=(lo, hi), args=(0.0,), xtol=1e-12, ftol=1e-12, gtol=1e-12)
        d = float(np.linalg.norm(fine.fun[:3]))
        if best is None or d < best[0] - 1e-9:
            best = (d, fine.x)
        if d < 1e-6:
            break
    q = q_open.copy()
    q[idx] = best[1]
    return tuple(float(v) for v in q)


def tip_to_tip(hand: HandKinematics, fingers: tuple[str, ...] = OPPOSING) -> Motion:
    """From the open hand the thumb meets each finger in turn, holds, and returns to open."""
    q_open = open_pose(hand)
    contacts = [np.array(contact_pose(hand.name, f)) for f in fingers]
    period = APPROACH + HOLD + RELEASE

    def at(t: float) -> np.ndarray:
        i = int(min(max(t, 0.0) // period, len(contacts) - 1))
        local = t - i * period
        if local <= APPROACH:
            s = ease(local / APPROACH)
        elif local <= APPROACH + HOLD:
            s = 1.0
        else:
            s = 1.0 - ease((local - APPROACH - HOLD) / RELEASE)
        return q_open + s * (contacts[i] - q_open)

    return Motion("tip_to_tip" if fingers == OPPOSING else "pinch", period * len(contacts), at)


def closing(hand: HandKinematics, period: float = 4.0, repeat: bool = False) -> Motion:
    """Every flexion joint closes uniformly (sphere grasp), the thumb opposing; `repeat`: open/close cycles."""
    q_open = open_pose(hand)
    q_closed = q_open.copy()
    for i, name in enumerate(hand.joint_names):
        if not name.endswith(("_abd", "_cmc_rot")):
            q_closed[i] = hand.lower[i] + 0.7 * (hand.upper[i] - hand.lower[i])
    q_closed = hand.clamp(q_closed)

    def at(t: float) -> np.ndarray:
        s = 0.5 - 0.5 * np.cos(2 * np.pi * t / period) if repeat else ease(t / period)
        return q_open + s * (q_closed - q_open)

    return Motion("open_close" if repeat else "sphere", period, at)


def smooth_random(hand: HandKinematics, seed: int = 0, duration: float = 20.0) -> Motion:
    """Sums of slow sinusoids per joint (0.1–0.6 Hz), seeded, kept inside the limits."""
    rng = np.random.default_rng(seed)
    freqs = rng.uniform(0.1, 0.6, (3, hand.nq))
    phases = rng.uniform(0, 2 * np.pi, (3, hand.nq))
    mid, half = hand.mid_range(), (hand.upper - hand.lower) / 2

    def at(t: float) -> np.ndarray:
        wave = np.sin(2 * np.pi * freqs * t + phases).sum(axis=0) / 3.0
        return hand.clamp(mid + 0.8 * half * wave)

    return Motion("random", duration, at)


MOTIONS = ("tip_to_tip", "sphere", "cylinder", "open_close", "random")


def make_motion(name: str, hand: HandKinematics) -> Motion:
    if name == "tip_to_tip":
        return tip_to_tip(hand)
    if name == "cylinder":
        return tip_to_tip(hand, ("index",))
    if name == "sphere":
        return closing(hand)
    if name == "open_close":
        return closing(hand, repeat=True)
    if name == "random":
        return smooth_random(hand)
    raise ParameterError(f"unknown motion {name!r}: known motions are {', '.join(MOTIONS)}")
