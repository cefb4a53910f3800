"""`handmap bench fit`: the keypoint fit on a recording — time per frame, residual, jitter, filter lag, pinches.

Definitions (the JSON's fields):
- `fit_us`: `KeypointFitter.fit` wall time per frame [µs] (checks, palm frame, fit, pinch stage), every frame of
  `repeats` passes over the clip; on a shared machine its p99 is mostly other processes (`load_avg` says how busy).
  `fit_cpu_us`: the same calls' CPU time of this thread [µs], what the fit costs when it has a core to itself.
- `residual_mm`: distance from each keypoint the fit matches (15 a frame: finger PIP, DIP, tip; thumb MCP, IP,
  tip) to the person-scaled model's point at the fitted (within-limits) angles; the wrist and digit bases are the
  model's own points, left out. `residual_by_digit_mm`: the same per digit, with the p99 of each of its three
  points (base to tip).
- `jitter`: on still stretches (frames whose 15-frame mean keypoint speed is below 30 mm/s, else the slowest
  fifth), each point's distance from the midpoint of its neighbours in time (motion that a straight path does not
  explain), median, raw and after the One-Euro filter; `step_*` the plain frame-to-frame motion there.
- `lag_ms`: the time shift that best aligns the filtered stream with the raw one (least squares, 0.05-frame steps).
- `pinch`: per finger the smallest person thumb–finger tip distance and the smallest PH one after the fit.
- `video` (video input): frames, frames with a hand, MediaPipe's time per frame, and frames per second through
  decoding + MediaPipe (model load included).
"""

from __future__ import annotations

import os
import time
from collections import Counter
from pathlib import Path

import numpy as np

from shared.algorithms.fitting.filters import OneEuroFilter
from shared.algorithms.fitting.fit import FITTED_POINTS, KeypointFitter
from shared.algorithms.fitting.pinch import FINGERS
from shared.core.errors import MessageError
from shared.models.human.keypoint_files import load_keypoints
from shared.models.human.layouts import DIGIT_POINTS

KEYPOINT_SUFFIXES = (".npy", ".npz")
STILL_SPEED = 0.030  # [m/s]
DIGIT_NAMES = ("thumb", "index", "middle", "ring", "little")


def _video(path: str, model: str | None) -> tuple[np.ndarray, np.ndarray, float, dict]:
    from shared.models.human.video import video_keypoints

    start = time.perf_counter()
    frames = list(video_keypoints(path, model))
    elapsed = time.perf_counter() - start
    hands = [f for f in frames if f.hand is not None]
    if not hands:
        raise MessageError("no_hand", f"{path}: MediaPipe found no hand in {len(frames)} frames")
    points = np.array([f.hand.points for f in hands if f.hand is not None])  # (all of them)
    times = np.array([f.t for f in hands])
    detect = np.array([f.detect_ms for f in frames])
    span = frames[-1].t - frames[0].t if len(frames) > 1 else 0.0
    rate = (len(frames) - 1) / span if span > 0 else 30.0
    info = {
        "frames": len(frames),
        "detected": len(hands),
        "detect_ms": {"median": float(np.median(detect)), "p99": float(np.percentile(detect, 99))},
        "mediapipe_fps": float(1000.0 / np.median(detect)),
        "decode_and_detect_fps": float(len(frames) / elapsed),
    }
    return points, times, rate, info


def _still(points: np.ndarray, rate: float) -> np.ndarray:
    step = np.sqrt(((points[1:] - points[:-1]) ** 2).sum(axis=2)).mean(axis=1) * rate  # [m/s] (T-1,)
    speed = np.convolve(step, np.ones(15) / 15, mode="same")
    still = speed < STILL_SPEED
    if still.sum() < 10:
        still = speed <= np.percentile(speed, 20)
    return still  # (T-1,): frame i+1 with its neighbours i, i+2


def _jitter(points: np.ndarray, still: np.ndarray) -> tuple[float, float]:
    mid = np.sqrt(((points[1:-1] - 0.5 * (points[:-2] + points[2:])) ** 2).sum(axis=2))  # (T-2, 21)
    step = np.sqrt(((points[1:] - points[:-1]) ** 2).sum(axis=2))  # (T-1, 21)
    return float(np.median(mid[still[:-1]]) * 1e3), float(np.median(step[still]) * 1e3)


def _lag_frames(raw: np.ndarray, filtered: np.ndarray, longest: float = 4.0) -> float:
    best, best_s = np.inf, 0.0
    n = len(raw)
    for s in np.arange(0.0, longest + 1e-9, 0.05):
        i, frac = int(s), s - int(s)
        if n - i - 1 < 10:
            break
        # raw at (t − s), linearly interpolated, against filtered at t
        shifted = (1 - frac) * raw[1 : n - i] + frac * raw[: n - i - 1]
        err = float(((filtered[i + 1 :] - shifted) ** 2).mean())
        if err < best:
            best, best_s = err, s
    return best_s


def run(
    path: str,
    rate: float | None = None,
    side: str = "right",
    hand_model: str | None = None,
    filtered: bool = True,
    repeats: int = 3,
) -> dict:
    """Fit every frame of `path` (keypoint file or video) `repeats` times; the figures of the module docstring."""
    video = None
    if Path(path).suffix.lower() in KEYPOINT_SUFFIXES:
        rec = load_keypoints(path, rate)
        keep = rec.detected & np.isfinite(rec.points).all(axis=(1, 2))
        raw, times, rate_hz = rec.points[keep], rec.times[keep], rec.rate_hz
    else:
        raw, times, rate_hz, video = _video(path, hand_model)
    one_euro = OneEuroFilter()
    smooth = np.array([one_euro(p, float(t)) for p, t in zip(raw, times)])
    inputs = smooth if filtered else raw
    fit_us: list[float] = []
    cpu_us: list[float] = []
    residual, human, ph, all_residual = [], [], [], []
    rejected: Counter[str] = Counter()
    fitter = KeypointFitter(side=side)
    for rep in range(repeats):
        fitter = KeypointFitter(side=side, ph=fitter.ph)
        for p, t in zip(inputs, times):
            start = time.thread_time_ns()
            try:
                result = fitter.fit(p, float(t))
            except MessageError as exc:
                if rep == 0:
                    rejected[exc.reason] += 1
                continue
            cpu_us.append((time.thread_time_ns() - start) / 1e3)
            fit_us.append(result.fit_us)
            if rep == 0:
                residual.append(result.residual[FITTED_POINTS])
                all_residual.append(result.residual)
                human.append(result.human_distance)
                ph.append(result.ph_distance)
    if not residual:
        raise MessageError("no_frames", f"{path}: every frame was rejected ({dict(rejected)})")
    res_mm = np.concatenate(residual) * 1e3
    per_point = np.array(all_residual) * 1e3  # (frames, 21)
    us = np.array(fit_us)
    still = _still(raw, rate_hz)
    jitter_raw, step_raw = _jitter(raw, still)
    jitter_filtered, step_filtered = _jitter(smooth, still)
    human_mm, ph_mm = np.array(human) * 1e3, np.array(ph) * 1e3
    contact = fitter.pinch_stage.contact * 1e3
    out = {
        "input": str(path),
        "frames": len(residual),
        "rate_hz": float(rate_hz),
        "rejected": dict(rejected),
        "filtered": filtered,
        "fit_us": {"median": float(np.median(us)), "p99": float(np.percentile(us, 99)), "max": float(us.max())},
        "fit_cpu_us": {"median": float(np.median(cpu_us)), "p99": float(np.percentile(cpu_us, 99))},
        "residual_mm": {
            "median": float(np.median(res_mm)),
            "p99": float(np.percentile(res_mm, 99)),
            "max": float(res_mm.max()),
        },
        "residual_by_digit_mm": {
            name: {
                "median": float(np.median(per_point[:, DIGIT_POINTS[c, 1:]])),
                "p99": float(np.percentile(per_point[:, DIGIT_POINTS[c, 1:]], 99)),
                "p99_by_point": [float(np.percentile(per_point[:, i], 99)) for i in DIGIT_POINTS[c, 1:]],
            }
            for c, name in enumerate(DIGIT_NAMES)
        },
        "jitter": {
            "raw_mm": jitter_raw,
            "filtered_mm": jitter_filtered,
            "reduction": jitter_raw / jitter_filtered if jitter_filtered > 0 else None,
            "step_raw_mm": step_raw,
            "step_filtered_mm": step_filtered,
            "still_frames": int(still.sum()),
        },
        "lag_ms": _lag_frames(raw, smooth) * 1000.0 / rate_hz,
        "pinch": {
            f: {
                "human_min_mm": float(human_mm[:, i].min()),
                "ph_min_mm": float(ph_mm[:, i].min()),
                "contact_mm": float(contact[i]),
            }
            for i, f in enumerate(FINGERS)
        },
        "load_avg": list(os.getloadavg()),
        "cpus": os.cpu_count(),
    }
    if video is not None:
        out["video"] = video
    return out
