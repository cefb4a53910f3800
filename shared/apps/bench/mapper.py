"""`handmap bench mapper`: map the tip-to-tip motion from the primary hand and report speed and accuracy."""

from __future__ import annotations

import numpy as np

from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.models.hands import load_hand
from shared.models.human.motions import PH_TOUCH, tip_to_tip


def run(
    hand: str,
    mode: str,
    frames: int,
    primary: str = "paradigmatic",
    rate: float | None = None,
    collision_step: bool = True,
) -> dict:
    """With `rate` [Hz] the frames are stamped `rate` apart (as the source does), so the session applies the
    velocity limit as the mapper service does; without, frames carry no time and the mapping alone is measured.
    `collision_step` False maps without the collision step, to compare against."""
    ph, th = load_hand(primary), load_hand(hand)
    params = resolve_parameters(th.config.mapping, {"mode": mode, "collision_avoidance": collision_step})
    mapper = Mapper(ph, th, params)
    session = MappingSession(mapper)
    opposing = tuple(th.config.finger(f).source for f in th.fingers if f != "thumb")
    motion = tip_to_tip(ph, tuple(f for f in ("index", "middle", "ring", "little") if f in opposing))
    if rate:
        frames = max(2, round(motion.duration * rate))
    times = np.linspace(0.0, motion.duration, frames)
    compute = np.empty(frames)
    solved = np.zeros(frames, dtype=bool)  # the frames with some k > 0: those that ran the IK
    gap = {f: np.inf for f in th.fingers if f != "thumb"}
    phase_error = 0.0
    max_step = 0.0
    previous = None
    thumb = th.fingers.index("thumb")
    sources = {f: ph.fingers.index(th.config.finger(f).source) for f in gap}
    for i, t in enumerate(times):
        q_ph = motion(float(t))
        result = session.step(q_ph, round(t * 1e9) if rate else None)
        compute[i] = result.compute_ns / 1e3
        solved[i] = bool((result.k > 0.0).any())
        ph_tips = ph.tip_positions(q_ph)
        th_tips = th.tip_positions(result.q)
        for f, src in sources.items():
            if np.linalg.norm(ph_tips[src] - ph_tips[0]) < PH_TOUCH:
                gap[f] = min(gap[f], float(np.linalg.norm(th_tips[th.fingers.index(f)] - th_tips[thumb])))
        q_map = mapper.joint_map(q_ph)
        for row, f in enumerate(th.fingers):
            if result.k[row] == 0.0:
                cols = th.finger_joint_index[f]
                phase_error = max(phase_error, float(np.abs(result.q[cols] - q_map[cols]).max()))
        if previous is not None:
            max_step = max(max_step, float(np.abs(result.q - previous).max()))
        previous = result.q
    return {
        "hand": hand,
        "mode": mode,
        "collision_step": collision_step,
        "frames": frames,
        "rate_hz": rate,
        "compute_us": _summary(compute),
        # The IK frames alone: in workspace mode most frames are joint-phase ones, whose cost the median shows.
        "ik_frames": int(solved.sum()),
        "ik_compute_us": _summary(compute[solved]) if solved.any() else None,
        "contact_gap_mm": {f: (round(v * 1e3, 4) if np.isfinite(v) else None) for f, v in gap.items()},
        "joint_phase_error_max_rad": phase_error,
        "max_joint_step_rad": max_step,
        "workspace_from_cache": mapper.workspace_from_cache,
    }


def _summary(us: np.ndarray) -> dict:
    """Median, p99 and max of per-frame times [µs]."""
    return {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "max": float(us.max())}
