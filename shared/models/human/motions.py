"""Primary-hand motions: deterministic functions of time [s] → PH joint vector [rad].

The glove emulator plays them and the evaluation and benchmarks map them. Contact poses are found by PH inverse
kinematics, so in the tip-to-tip, pinch and rod-pinch motions the PH thumb and finger tips really meet (to < 0.01 mm).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from shared.core.cache import cache_dir, write_atomically
from shared.core.errors import ParameterError
from shared.models.hands import HandKinematics, load_hand
from shared.models.hands.digest import model_digest

log = logging.getLogger("handmap.motions")
CONTACT_FORMAT_VERSION = 1  # bump when how contact poses are solved changes
ROD_PINCH_FORMAT_VERSION = 1  # bump when how the rod pinch's contact pose is solved changes

OPPOSING = ("index", "middle", "ring", "little")
# [m] PH thumb–finger tip distance under which the PH tips touch: the contact poses meet closer than 1e-5 m
PH_TOUCH = 1e-4
APPROACH, HOLD, RELEASE = 1.5, 0.5, 1.5  # [s] each tip-to-tip contact: in, held, out
# The rod pinch's index closes from the tip: each joint's share of the approach [fraction of APPROACH].
ROD_PINCH_WINDOWS = {"index_dip": (0.0, 0.6), "index_pip": (0.2, 0.8), "index_mcp": (0.4, 1.0)}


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

    Solved once per hand model and cached with the workspaces (shared/core/cache.py): the solve takes ~0.1 s a finger,
    which a restarted glove emulator would otherwise spend before its first frame.
    """
    hand = load_hand(hand_name)
    label = f"contact:{finger}:v{CONTACT_FORMAT_VERSION}"
    return _cached_pose(hand, label, lambda: _solve_contact_pose(hand, finger), name=finger)


def _solve_contact_pose(hand: HandKinematics, finger: str) -> tuple[float, ...]:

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

    q = q_open.copy()
    q[idx] = _multistart(gap, natural, lo, hi)
    return tuple(float(v) for v in q)


def _multistart(gap: Callable[..., np.ndarray], natural: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The joints x within [lo, hi] whose tips meet: `gap(x, reg)` (the tip gap [m], 3 rows, then reg-weighted
    pulls towards `natural`) solved from `natural`, then from seeded random starts until a gap under 1 µm; each
    start a regularized solve, then an unregularized one from there. Deterministic."""
    from scipy.optimize import least_squares  # (its import alone takes 0.3 s: only when solving)

    best: tuple[float, np.ndarray] | None = None  # (tip gap [m], joint angles [rad]) of the closest solve
    for seed in range(6):
        start = natural if seed == 0 else np.random.default_rng(seed).uniform(lo, hi)
        rough = least_squares(gap, start, bounds=(lo, hi), args=(0.01,))
        fine = least_squares(gap, rough.x, bounds=(lo, hi), args=(0.0,), xtol=1e-12, ftol=1e-12, gtol=1e-12)
        d = float(np.linalg.norm(fine.fun[:3]))
        if best is None or d < best[0] - 1e-9:
            best = (d, fine.x)
        if d < 1e-6:
            break
    assert best is not None  # the first seed always sets it
    return best[1]


def _cached_pose(
    hand: HandKinematics, label: str, solve: Callable[[], tuple[float, ...]], name: str | None = None
) -> tuple[float, ...]:
    """A solved pose from the cache (shared/core/cache.py), keyed by the hand model and `label`, else `solve()` stored;
    the file is named after `name` (default: the label's first field)."""
    key = model_digest((hand,), label.encode()).hexdigest()[:32]
    path = cache_dir() / "motions" / f"{hand.name}--{name or label.split(':')[0]}--{key}.json"
    try:
        q = json.loads(path.read_text())
        if len(q) == hand.nq and all(isinstance(v, float) for v in q):
            return tuple(q)
    except (OSError, ValueError):
        pass
    q = solve()
    try:
        write_atomically(path, json.dumps(q).encode())  # floats round-trip exactly through JSON
    except OSError as exc:
        log.warning("cannot write the pose cache %s (%s); continuing without it", path, exc)
    return q


@cache
def rod_pinch_pose(hand_name: str) -> tuple[float, ...]:
    """The thin rod's pinch contact: the index's MCP extended and its PIP and DIP fully flexed (at their limits),
    the thumb tip meeting the index tip (the thumb's joints and the index's abduction solved, least squares).

    Not a pad-to-pad pinch with the index nearly extended: this PH's thumb is short (25 + 15 + 10 mm from its CMC,
    31 mm from the index's MCP), and its tip meets the 82 mm index's tip only once the index has flexed 2.5 rad
    in all (MCP + PIP + DIP, the least there is). The pose nearest the open hand flexes the MCP 1.1 rad, and under
    the joint maps the TH index then swings its whole finger through the point where the tips later meet before
    the Cartesian phase (first touch at k = 0 on dlr_hit2 and ubhand4 workspace). With the MCP extended, all the
    flexion is distal: the finger hooks onto the thumb instead of swinging down onto it.
    """
    hand = load_hand(hand_name)
    label = f"rod_pinch:v{ROD_PINCH_FORMAT_VERSION}"
    return _cached_pose(hand, label, lambda: _solve_rod_pinch_pose(hand))


def _solve_rod_pinch_pose(hand: HandKinematics) -> tuple[float, ...]:

    q = open_pose(hand)
    names = {n: i for i, n in enumerate(hand.joint_names)}
    q[names["index_mcp"]] = hand.lower[names["index_mcp"]]
    for joint in ("index_pip", "index_dip"):
        q[names[joint]] = hand.upper[names[joint]]
    free = np.concatenate([hand.finger_joint_index["thumb"], [names["index_abd"]]])
    thumb, index = hand.fingers.index("thumb"), hand.fingers.index("index")
    lo, hi = hand.lower[free], hand.upper[free]
    natural = np.clip(q[free] + 0.25 * (hi - lo), lo, hi)  # a quarter of each range from the open hand

    def gap(x: np.ndarray, reg: float) -> np.ndarray:
        trial = q.copy()
        trial[free] = x
        tips = hand.tip_positions(trial)
        return np.concatenate([tips[thumb] - tips[index], reg * (x - natural)])

    q[free] = _multistart(gap, natural, lo, hi)
    return tuple(float(v) for v in q)


def rod_pinch(hand: HandKinematics) -> Motion:
    """The thin cylinder's pinch: from the open hand to `rod_pinch_pose`, held, and back to open.

    On the way in the index closes from its tip, DIP first, then PIP, then MCP (`ROD_PINCH_WINDOWS`), the thumb
    and the abduction over the whole approach, so that the distal phalanx leads into the pinch. With every joint
    in step, allegro's index (workspace mapping) still crossed the tips' meeting point at k = 0.08, and dlr_hit2's
    (workspace) closed beside the rod once held.
    """
    q_open = open_pose(hand)
    q_contact = np.array(rod_pinch_pose(hand.name))
    windows = np.array([ROD_PINCH_WINDOWS.get(name, (0.0, 1.0)) for name in hand.joint_names])

    def approach(x: float) -> np.ndarray:
        s = np.array([ease((x - a) / (b - a)) for a, b in windows])
        return q_open + s * (q_contact - q_open)

    def at(t: float) -> np.ndarray:
        if t <= APPROACH:
            return approach(t / APPROACH)
        if t <= APPROACH + HOLD:
            return q_contact.copy()
        return q_open + (1.0 - ease((t - APPROACH - HOLD) / RELEASE)) * (q_contact - q_open)

    return Motion("cylinder", APPROACH + HOLD + RELEASE, at)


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
# [s] a repeated motion that ends away from its start goes back to it in this long, eased (zero speed at both
# ends): as long as a tip-to-tip release, so the way back is no faster than the motions' own moves.
RETURN_S = RELEASE
SAME_POSE = 1e-9  # [rad] a motion whose end is within this of its start repeats without a way back


def return_s(motion: Motion) -> float:
    """[s] how long a repeated `motion` takes from its last pose back to its first: 0 for one that ends where it
    starts (tip to tip, cylinder, open/close), `RETURN_S` otherwise (the sphere ends closed, random anywhere)."""
    if motion.duration <= 0:
        return 0.0
    apart = np.max(np.abs(motion(motion.duration) - motion(0.0)))
    return 0.0 if apart <= SAME_POSE else RETURN_S


def times_played(motion: Motion, played_s: float) -> float:
    """How many times `played_s` [s] of a repeating `motion` goes through it [-]: 1.0 at its end; each way back
    counts towards the repetition it leads to."""
    if motion.duration <= 0:
        return 0.0
    if played_s <= motion.duration:
        return played_s / motion.duration
    return 1.0 + (played_s - motion.duration) / (motion.duration + return_s(motion))


def way_back(q_from: np.ndarray, q_start: np.ndarray, x: float) -> np.ndarray:
    """The pose at fraction `x` [0, 1] of the way from `q_from` (where the motion, or its grasp, ended) back to its
    start `q_start`, eased: no jump and no sudden speed where a repetition joins the next [rad]."""
    return q_from + ease(x) * (q_start - q_from)


def make_motion(name: str, hand: HandKinematics) -> Motion:
    if name == "tip_to_tip":
        return tip_to_tip(hand)
    if name == "cylinder":
        return rod_pinch(hand)
    if name == "sphere":
        return closing(hand)
    if name == "open_close":
        return closing(hand, repeat=True)
    if name == "random":
        return smooth_random(hand)
    raise ParameterError(f"unknown motion {name!r}: known motions are {', '.join(MOTIONS)}")
