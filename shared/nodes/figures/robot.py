"""A robot hand's figures in a session (`handmap run --robot`): its measured state (`th/<hand>/state` from the
ros2 service, `HandState.measured_by` set) beside the commands it was sent.

Per hand: the measured states' rate (their measurement stamps) and age (the service's receipt − the robot's
stamp), whether the robot went stale, the tracking lag and error commanded vs measured
(shared/algorithms/figures/tracking.py) and the thumb–finger tip distances of the measured joints (forward
kinematics: the tips a robot state carries). Commands are kept from the hand's first measured state on.
"""

from __future__ import annotations

import numpy as np

from shared.algorithms.figures.stats import percentiles_us, rate_hz
from shared.algorithms.figures.tracking import tracking_figures
from shared.models.hands import HandKinematics
from shared.nodes.figures.pinch import TipGaps
from shared.wire.messages import HandState, JointCommand

MAX_SAMPLES = 120_000  # per series: two minutes at 1 kHz; the figures cover the first this many


class _Series:
    """Stamps [ns] and joint vectors [rad], appended up to MAX_SAMPLES."""

    def __init__(self) -> None:
        self.stamps: list[int] = []
        self.values: list[list[float]] = []
        self.left_out = 0

    def add(self, stamp_ns: int, values) -> None:
        if len(self.stamps) >= MAX_SAMPLES:
            self.left_out += 1
            return
        self.stamps.append(stamp_ns)
        self.values.append(list(values))

    def arrays(self, nq: int) -> tuple[np.ndarray, np.ndarray]:
        return np.array(self.stamps, dtype=np.int64), np.array(self.values, dtype=float).reshape(-1, nq)


class RobotFigures:
    def __init__(self, kin: HandKinematics, measured_by: str):
        self.kin, self.measured_by = kin, measured_by
        self.commands, self.measured = _Series(), _Series()
        self.ages_ns: list[int] = []
        self.gaps = TipGaps(kin)
        self.tip_min = np.full(len(self.gaps.fingers), np.inf)
        self.tip_max = np.full(len(self.gaps.fingers), -np.inf)
        self.tip_sum = np.zeros(len(self.gaps.fingers))
        self.tip_count = 0
        self.stale_states = 0
        self.stale_now = False
        self.went_stale = 0  # times the robot went silent

    def add_command(self, command: JointCommand) -> None:
        if not command.stale and len(command.positions) == self.kin.nq:
            self.commands.add(command.header.stamp_ns, command.positions)

    def add_state(self, state: HandState) -> None:
        if state.state_stale:
            self.stale_states += 1
            self.went_stale += not self.stale_now
            self.stale_now = True
            return
        self.stale_now = False
        if len(state.positions) != self.kin.nq:
            raise ValueError(f"{self.kin.name} robot state with {len(state.positions)} joints, expected {self.kin.nq}")
        self.measured.add(state.measured_stamp_ns, state.positions)
        if len(self.ages_ns) < MAX_SAMPLES:
            self.ages_ns.append(state.header.stamp_ns - state.measured_stamp_ns)
        gaps = self.gaps.of_state(state)
        if gaps is not None:
            np.minimum(self.tip_min, gaps, out=self.tip_min)
            np.maximum(self.tip_max, gaps, out=self.tip_max)
            self.tip_sum += gaps
            self.tip_count += 1

    def summary(self) -> dict:
        """{"measured_by", "states", "rate_hz", "age_us" {p50, p99, max}, "stale" (it went silent at some point),
        "stale_at_end", "stale_states", "went_stale", "tracking" (tracking_figures), "tips_mm" per finger
        {min, mean, max} of the thumb–finger tip distance}."""
        t_m, q_m = self.measured.arrays(self.kin.nq)
        t_c, q_c = self.commands.arrays(self.kin.nq)
        n = self.tip_count

        def mm(v: float) -> float | None:
            return round(float(v) * 1e3, 2) if n else None

        return {
            "measured_by": self.measured_by,
            "states": len(t_m) + self.measured.left_out,
            "rate_hz": round(rate_hz(t_m), 2),
            "age_us": {k: round(v, 1) for k, v in percentiles_us(self.ages_ns).items()} if self.ages_ns else None,
            "stale": self.went_stale > 0,
            "stale_at_end": self.stale_now,
            "stale_states": self.stale_states,
            "went_stale": self.went_stale,
            "tracking": tracking_figures(t_c, q_c, t_m, q_m, list(self.kin.joint_names)),
            "tips_mm": {
                f: {"min": mm(self.tip_min[i]), "mean": mm(self.tip_sum[i] / max(n, 1)), "max": mm(self.tip_max[i])}
                for i, f in enumerate(self.gaps.fingers)
            },
        }
