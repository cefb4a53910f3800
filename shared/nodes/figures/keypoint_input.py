"""The figures of a session driven by hand keypoints: the summary's `input` block, from the messages alone.

- `fit_us` {median, p99}: the source's fit time per frame (`KeypointFit.fit_us`);
- `residual_mm` {median, p99, max}: keypoint-to-fitted-point distance over the 15 points a frame that the fit
  matches (finger PIP, DIP, tip; thumb MCP, IP, tip), as `handmap bench fit` defines it;
- `pinch` {hand: {finger: ...}} per target hand and non-thumb finger: `human_min_mm`, the person's smallest
  thumb–finger tip distance (of the PH finger the TH finger maps from); `ph_min_mm`, the PH's after the fit;
  `th_command_min_mm`, the smallest TH thumb–finger tip distance of the commanded joints (forward kinematics of
  each fresh command); `th_sim_min_mm`, the smallest of the simulator's reported tip positions (HandState). The
  person's and the PH's minima are those of the side the hand follows: with both hands in view, a left robot
  hand's pinch is judged against the person's left hand;
- `sides` {side: ...} when more than one side was fitted: each side's frames fitted, fit time, residual and the
  person's and the PH's thumb–finger minima per finger, and the hands that follow it.

Constant memory (log-binned histograms, running minima): the logger of a long session keeps figures, not samples.
`FitFigures` is also what a keypoint source keeps of its own fits.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable, Mapping

import numpy as np

from shared.algorithms.figures.stats import Histogram
from shared.algorithms.fitting.fit import FITTED_POINTS
from shared.algorithms.fitting.pinch import FINGERS
from shared.models.hands import HandKinematics, load_hand
from shared.nodes.figures.pinch import TipGaps
from shared.wire.messages import HandKeypoints, HandState, JointCommand, KeypointFit, ServiceStatus

KEYPOINT_COUNTER = "keypoint_frames"  # the status counter that marks a service as a keypoint source
_FITTED = FITTED_POINTS.tolist()


class FitFigures:
    """Fit time, residual and thumb–finger minima over the frames fitted so far."""

    def __init__(self) -> None:
        self.fit_ns = Histogram()
        self.residual_nm = Histogram()  # [nm]: the histogram's bins suit values ≥ 1
        self.human_min = np.full(len(FINGERS), math.inf)  # [m] index, middle, ring, little
        self.ph_min = np.full(len(FINGERS), math.inf)  # [m]
        self.frames = 0

    def add(self, fit_us: float, residual_m, human_m, ph_m) -> None:
        """One fit: its time [µs], residual (21,) [m], person's and PH's thumb–finger distances (4,) [m]."""
        self.frames += 1
        self.fit_ns.add(fit_us * 1e3)
        residual = list(residual_m)
        if len(residual) == 21:
            for i in _FITTED:
                self.residual_nm.add(residual[i] * 1e9)
        if len(human_m) == len(FINGERS):
            np.minimum(self.human_min, np.asarray(human_m, dtype=float), out=self.human_min)
        if len(ph_m) == len(FINGERS):
            np.minimum(self.ph_min, np.asarray(ph_m, dtype=float), out=self.ph_min)

    def figures(self) -> dict:
        fit, res = self.fit_ns, self.residual_nm
        return {
            "fit_us": {"median": _value(fit.percentile(50), 1e-3), "p99": _value(fit.percentile(99), 1e-3)},
            "residual_mm": {
                "median": _value(res.percentile(50), 1e-6),
                "p99": _value(res.percentile(99), 1e-6),
                "max": _value(res.max, 1e-6),
            },
        }


def _value(x: float, scale: float) -> float | None:
    return float(x * scale) if math.isfinite(x) else None


def _mm(x: float) -> float | None:
    return float(x * 1e3) if math.isfinite(x) else None


class _TargetPinch:
    """One target hand's smallest thumb–finger tip distances, commanded and simulated [m] (shared/nodes/figures/pinch.py
    computes them, as for the `mapping` block's tip-to-tip gaps)."""

    def __init__(self, kin: HandKinematics):
        self.gaps = TipGaps(kin)
        self.fingers, self.sources = self.gaps.fingers, self.gaps.sources
        self.command_min = np.full(len(self.fingers), math.inf)
        self.sim_min = np.full(len(self.fingers), math.inf)

    def add_command(self, command: JointCommand) -> None:
        if (d := self.gaps.of_joints(np.array(command.positions))) is not None:
            np.minimum(self.command_min, d, out=self.command_min)

    def add_state(self, state: HandState) -> None:
        if (d := self.gaps.of_state(state)) is not None:
            np.minimum(self.sim_min, d, out=self.sim_min)


class KeypointInputMetrics:
    """Feeds on the session's messages once keypoints have been seen; `summary(...)` gives the `input` block."""

    def __init__(
        self, load: Callable[[str], HandKinematics] = load_hand, side_of: Callable[[str], str | None] | None = None
    ) -> None:
        """`load`: a hand by the name its messages carry; `side_of`: the PH side a target hand follows (the
        session's figures know it from the hand's mapping info), None where not known yet: the hand's own side."""
        self.load = load
        self.side_of = side_of or (lambda _hand: None)
        self.frames = 0  # HandKeypoints frames
        self.no_hand = 0  # of which the tracker saw no hand
        self.kind = ""
        self.fits = FitFigures()  # both sides together
        self.side_fits: dict[str, FitFigures] = {}  # per PH side fitted
        self.targets: dict[str, _TargetPinch | None] = {}

    @property
    def active(self) -> bool:
        return self.frames > 0 or self.fits.frames > 0

    def add(self, message) -> None:
        if isinstance(message, HandKeypoints):
            self.frames += 1
            self.no_hand += message.no_hand
        elif isinstance(message, KeypointFit):
            self.kind = message.input or self.kind
            fit = (message.fit_us, message.residual_m, message.human_distance_m, message.ph_distance_m)
            self.fits.add(*fit)
            self.side_fits.setdefault(message.side or "right", FitFigures()).add(*fit)
        elif not self.active:
            return
        elif isinstance(message, JointCommand):
            if not message.stale and (target := self._target(message.hand)) is not None:
                target.add_command(message)
        elif isinstance(message, HandState) and (target := self._target(message.hand)) is not None:
            target.add_state(message)

    def _target(self, hand: str) -> _TargetPinch | None:
        if hand not in self.targets:
            try:
                self.targets[hand] = _TargetPinch(self.load(hand))
            except Exception:  # a hand this machine does not know: no pinch figures for it
                self.targets[hand] = None
        return self.targets[hand]

    def summary(self, rate_hz: float, statuses: Mapping[str, ServiceStatus]) -> dict | None:
        """The `input` block: `rate_hz` [Hz] is the keypoint stream's achieved rate; the rejections are those of
        the keypoint sources (services with a `keypoint_frames` counter)."""
        if not self.active:
            return None
        rejected: Counter[str] = Counter()
        for status in statuses.values():
            if KEYPOINT_COUNTER in status.counters:
                rejected.update(dict(status.rejected))
        fits = self.fits
        pinch = {}
        hands_by_side: dict[str, list[str]] = {}
        for hand, target in sorted(self.targets.items()):
            if target is None:
                continue
            side = self.side_of(hand) or target.gaps.kin.config.side
            hands_by_side.setdefault(side, []).append(hand)
            side_fits = self.side_fits.get(side, FitFigures())  # (a side never fitted: no human or PH minima)
            human = dict(zip(FINGERS, side_fits.human_min.tolist()))
            ph = dict(zip(FINGERS, side_fits.ph_min.tolist()))
            pinch[hand] = {
                finger: {
                    "human_min_mm": _mm(human.get(source, math.inf)),
                    "ph_min_mm": _mm(ph.get(source, math.inf)),
                    "th_command_min_mm": _mm(command),
                    "th_sim_min_mm": _mm(sim),
                }
                for finger, source, command, sim in zip(
                    target.fingers, target.sources, target.command_min.tolist(), target.sim_min.tolist()
                )
            }
        out = {
            "kind": self.kind or None,  # None: no frame was fitted
            "frames": self.frames,
            "fitted": fits.frames,
            "no_hand": self.no_hand,
            "rate_hz": float(rate_hz),
            "rejected": dict(rejected),
            **fits.figures(),
            "pinch": pinch,
        }
        if len(self.side_fits) > 1:
            out["sides"] = {
                side: {
                    "fitted": f.frames,
                    **f.figures(),
                    "hands": hands_by_side.get(side, []),
                    "pinch": {
                        finger: {"human_min_mm": _mm(human), "ph_min_mm": _mm(ph)}
                        for finger, human, ph in zip(FINGERS, f.human_min.tolist(), f.ph_min.tolist())
                    },
                }
                for side, f in sorted(self.side_fits.items())
            }
        return out
