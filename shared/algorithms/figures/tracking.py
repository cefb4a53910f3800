"""How a robot followed its commands: the tracking lag (the delay that best aligns the measured joints with the
commanded ones) and the tracking error (measured − commanded, per joint), from two time series.

Both series are on one clock (a command's stamp is when the mapper published it, a measurement's when the robot
measured it, both wall-clock times on their hosts: across hosts, their clocks must agree). The commanded
positions between two commands are interpolated linearly; a measurement outside the commands' span is left out.
"""

from __future__ import annotations

import numpy as np

COARSE_STEP_NS = 5_000_000  # [ns] the first pass over the delays
FINE_STEP_NS = 250_000  # [ns] the second pass, around the first's best: the lag's resolution
MAX_LAG_NS = 1_000_000_000  # [ns] the longest delay looked for
MIN_SAMPLES = 10  # measurements inside the commands' span that a delay needs to be scored
MIN_MOTION_RAD = 1e-3  # [rad] a commanded range below this on every joint: no motion to align, no lag


def _errors(t_c: np.ndarray, q_c: np.ndarray, t_m: np.ndarray, q_m: np.ndarray, lag_ns: float) -> np.ndarray:
    """(n, J) measured − commanded at `t_m − lag`, for the measurements whose shifted time is in the commands'
    span."""
    t = t_m - lag_ns
    inside = (t >= t_c[0]) & (t <= t_c[-1])
    if inside.sum() < MIN_SAMPLES:
        return np.empty((0, q_c.shape[1]))
    t = t[inside]
    commanded = np.stack([np.interp(t, t_c, q_c[:, j]) for j in range(q_c.shape[1])], axis=1)
    return q_m[inside] - commanded


def _cost(t_c, q_c, t_m, q_m, lag_ns: float) -> float:
    e = _errors(t_c, q_c, t_m, q_m, lag_ns)
    return float(np.mean(e**2)) if e.size else np.inf


def best_lag_ns(t_c: np.ndarray, q_c: np.ndarray, t_m: np.ndarray, q_m: np.ndarray) -> float | None:
    """[ns] the delay d in [0, MAX_LAG_NS] minimizing the mean squared measured − commanded(t − d) error, to
    FINE_STEP_NS; None without commanded motion or too few measurements."""
    if len(t_c) < 2 or np.ptp(q_c, axis=0).max() < MIN_MOTION_RAD:
        return None
    coarse = np.arange(0, MAX_LAG_NS + 1, COARSE_STEP_NS)
    costs = [_cost(t_c, q_c, t_m, q_m, float(d)) for d in coarse]
    if not np.isfinite(costs).any():
        return None
    best = float(coarse[int(np.argmin(costs))])
    fine = np.arange(max(0.0, best - COARSE_STEP_NS), best + COARSE_STEP_NS + 1, FINE_STEP_NS)
    costs = [_cost(t_c, q_c, t_m, q_m, float(d)) for d in fine]
    return float(fine[int(np.argmin(costs))])


def tracking_figures(
    t_c_ns: np.ndarray, q_c: np.ndarray, t_m_ns: np.ndarray, q_m: np.ndarray, joint_names: list[str]
) -> dict:
    """{"lag_ms", "error_rad": {"rms", "max"} per joint and "rms_all" (measured − commanded at the same moment),
    "error_at_lag_rad" (the same, the commands shifted by the lag), "samples"} of commands (`t_c_ns` (n,) [ns],
    `q_c` (n, J) [rad]) and measurements (`t_m_ns` (m,), `q_m` (m, J)). Figures without data are None."""
    order = np.argsort(t_c_ns, kind="stable")
    t0 = int(t_c_ns[order[0]]) if len(order) else 0
    t_c = (np.asarray(t_c_ns, dtype=np.int64)[order] - t0).astype(float)
    q_c = np.asarray(q_c, dtype=float)[order]
    t_m = (np.asarray(t_m_ns, dtype=np.int64) - t0).astype(float)
    q_m = np.asarray(q_m, dtype=float)

    def block(e: np.ndarray) -> dict:
        if not e.size:
            return {"rms": None, "max": None, "rms_all": None}
        rms, peak = np.sqrt(np.mean(e**2, axis=0)), np.abs(e).max(axis=0)
        return {
            "rms": dict(zip(joint_names, rms.round(6).tolist())),
            "max": dict(zip(joint_names, peak.round(6).tolist())),
            "rms_all": round(float(np.sqrt(np.mean(e**2))), 6),
        }

    if len(t_c) < 2 or not len(t_m):
        return {"lag_ms": None, "error_rad": block(np.empty(0)), "error_at_lag_rad": block(np.empty(0)), "samples": 0}
    now = _errors(t_c, q_c, t_m, q_m, 0.0)
    lag = best_lag_ns(t_c, q_c, t_m, q_m)
    return {
        "lag_ms": None if lag is None else round(lag / 1e6, 3),
        "error_rad": block(now),
        "error_at_lag_rad": block(np.empty(0) if lag is None else _errors(t_c, q_c, t_m, q_m, lag)),
        "samples": len(now),
    }
