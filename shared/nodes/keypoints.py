"""The keypoint source's logic: a tracker's HandKeypoints frame checked, filtered, fitted to the paradigmatic
hand (PH), and turned into the PH frame to publish, with how it was fitted.

- Bad frames (wrong point count, NaN/inf, all zeros, implausible bones, a hand of the other side, time going
  backwards, an unknown layout) are rejected by reason (`Rejections`), leave no trace in the filter or the fit,
  and give nothing to publish.
- A frame with no hand (`no_hand`) is counted and gives nothing either: the last fit holds, and after
  `--stale-after` the mapper's stale rule holds its command.
- The node fits one of the person's hands (`side`) and drives one PH (`ph_side`), on that PH's keys
  (`keys.ph(ph_side, kind)`: ph/<kind> the right PH's, ph/left/<kind> the left's), its frames of hand
  `paradigmatic` or `paradigmatic_left` with HandJoints.side and KeypointFit.side = `ph_side`. Both PHs have the
  same joints, so the fit is of the right PH whichever the side: a left hand is mirrored into it (the fitter's
  `side`), and its angles drive the left PH as they are. A left hand driving the right PH (`--input-side left`
  in a one-hand session) is that same mirror. Two hands are two nodes.
- Lineage: the PH frame's `lineage` names the keypoints frame (its seq; its `capture_stamp_ns`, else its header
  stamp), which the mapper carries into the command, so end to end runs from when the keypoints were taken.
  The frame time the filter and the fit see is that same stamp [s].
"""

from __future__ import annotations

import copy
import logging
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from shared.algorithms.fitting.filters import OneEuroFilter
from shared.algorithms.fitting.fit import KeypointFitter
from shared.algorithms.fitting.pinch import DEFAULT_CONTACT
from shared.core.errors import MessageError, ParameterError
from shared.models.hands.registry import PRIMARY_BY_SIDE
from shared.models.human.keypoint_checks import check_points, check_side, check_time
from shared.models.human.layouts import LAYOUTS, MEDIAPIPE21, point_count
from shared.models.human.palm import mirror, to_palm
from shared.nodes.base import Envelope, Rejections
from shared.nodes.figures.keypoint_input import FitFigures
from shared.wire.messages import Control, HandJoints, HandKeypoints, KeypointFit
from shared.wire.transport.keys import CONTROL, ph

PRIMARY = PRIMARY_BY_SIDE["right"]


@dataclass(frozen=True)
class KeypointConfig:
    """side: the person's hand when a frame does not say (a left one is fitted mirrored); ph_side: the PH it
    drives (its keys and hand); input: what
    feeds the source ("file", "video", "camera", "zenoh"), for the records; filter: One-Euro filter the points
    before the fit, with min_cutoff [Hz], beta [s/m], d_cutoff [Hz]; contact_distance [m]: a person's
    thumb–finger tip distance at or below this is a touch (`shared.algorithms.fitting.pinch`), one for every finger
    or four (index, middle, ring, little: a person's calibration, `pinch.calibrate_contact`); paused: fit nothing
    until a START control message."""

    side: str = "right"
    ph_side: str = "right"
    input: str = "zenoh"
    filter: bool = False
    min_cutoff: float = 1.0
    beta: float = 40.0
    d_cutoff: float = 1.0
    contact_distance: float | tuple[float, float, float, float] = DEFAULT_CONTACT
    paused: bool = False

    def __post_init__(self) -> None:
        check_side(self.side)
        check_side(self.ph_side)
        contact = np.asarray(self.contact_distance, dtype=float)
        if contact.shape not in ((), (4,)) or not (np.isfinite(contact).all() and (contact > 0).all()):
            raise ParameterError(f"contact distance {self.contact_distance} m: expected > 0, one or four values")
        OneEuroFilter(self.min_cutoff, self.beta, self.d_cutoff)  # checks the parameters


class KeypointOutput(NamedTuple):
    joints: HandJoints  # the PH frame to publish on its side's ph/joints (unstamped)
    fit: KeypointFit  # how it was fitted, for its side's ph/fit (unstamped), published after the frame


def keypoints_message(
    points: np.ndarray | None,
    side: str,
    capture_stamp_ns: int,
    layout: str = MEDIAPIPE21,
    confidence: np.ndarray | None = None,
) -> HandKeypoints:
    """A HandKeypoints frame (unstamped) of (N, 3) points [m] in `layout`, or of no hand (`points` None)."""
    msg = HandKeypoints(side=side, layout=layout, capture_stamp_ns=capture_stamp_ns, no_hand=points is None)
    if points is not None:
        msg.positions_m.extend(np.asarray(points, dtype=float).ravel().tolist())
    if confidence is not None:
        msg.confidence.extend(np.asarray(confidence, dtype=float).ravel().tolist())
    return msg


def hand_frames(
    hands: Mapping[str, np.ndarray | None], fed: Mapping[str, str], capture_stamp_ns: int
) -> Iterator[tuple[str, HandKeypoints]]:
    """(PH side, HandKeypoints frame) of one input frame's hands ({the person's side: (21, 3) points [m] or None,
    no hand}) for each PH (`fed`: PH side -> the person's hand that drives it) whose hand the frame has: a hand
    that is None gives a `no_hand` frame (its PH holds), a hand absent from `hands` nothing (no frame of it at
    this time)."""
    for ph_side, hand in fed.items():
        if hand in hands:
            yield ph_side, keypoints_message(hands[hand], hand, capture_stamp_ns)


def origin_stamp_ns(msg: HandKeypoints) -> int:
    """Where the end-to-end path of a keypoints frame starts [ns]: its capture stamp, else its header stamp."""
    return msg.capture_stamp_ns or msg.header.stamp_ns


class KeypointNode:
    """`on_keypoints(msg, now_ns)` per HandKeypoints frame → a `KeypointOutput`, or None (rejected, no hand,
    paused). `figures` keeps the fit statistics; `no_hand` and `frames` count what came in."""

    def __init__(self, config: KeypointConfig, rejections: Rejections | None = None, log: logging.Logger | None = None):
        self.config = config
        self.log = log or logging.getLogger("handmap.source")
        self.rejections = rejections or Rejections(self.log)
        self.fitter = KeypointFitter(
            side=config.side, contact_distance=np.asarray(config.contact_distance, dtype=float)
        )
        self.filter = OneEuroFilter(config.min_cutoff, config.beta, config.d_cutoff) if config.filter else None
        self.running = not config.paused
        self.figures = FitFigures()
        self.frames = 0  # HandKeypoints frames received while running
        self.no_hand = 0
        self._t0: float | None = None
        self.primary = PRIMARY_BY_SIDE[config.ph_side]
        self.keypoints_stream = ph(config.ph_side, "keypoints")
        self.joints_stream, self.fit_stream = ph(config.ph_side, "joints"), ph(config.ph_side, "fit")
        self.subscribes = (self.keypoints_stream, CONTROL)
        # How the log names this node's frames: "keypoints" (the right PH's), "left keypoints".
        self.what = "keypoints" if config.ph_side == "right" else f"{config.ph_side} keypoints"

    def on_control(self, msg: Control) -> None:
        """START: fit from now on, from a fresh start (filter and time); STOP: fit nothing."""
        if msg.action == Control.START:
            self.running = True
            self.restart()
        elif msg.action == Control.STOP:
            self.running = False

    def restart(self) -> None:
        """Forget the stream's past (a new playback): the filter, the frame times; the person's calibration stays."""
        if self.filter is not None:
            self.filter.reset()
        self.fitter.last_time = None
        self._t0 = None

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        """Controls applied and each keypoint frame of its PH fitted in order: the PH frame (`ph/joints` or
        `ph/left/joints`), then how it was fitted (its `fit`), so that the command path's message goes out first."""
        for envelope in inputs:
            if envelope.stream == CONTROL:
                self.on_control(envelope.message)
            elif envelope.stream == self.keypoints_stream:
                out = self.on_keypoints(envelope.message, now_ns)
                if out is not None:
                    yield Envelope(self.joints_stream, out.joints)
                    yield Envelope(self.fit_stream, out.fit)

    def on_keypoints(self, msg: HandKeypoints, now_ns: int) -> KeypointOutput | None:
        """Check, filter and fit one frame received at `now_ns` [ns] (not used by the fit: the frame's own time is)."""
        if not self.running:
            return None
        self.frames += 1
        if msg.no_hand:
            self.no_hand += 1
            return None
        try:
            points = self._points(msg)
        except MessageError as exc:
            self.rejections.reject(exc, self.what)
            return None
        t = origin_stamp_ns(msg) / 1e9
        saved = copy.deepcopy(self.filter)
        try:
            check_time(t, self.fitter.last_time)  # before the filter sees the frame
            smooth = points if self.filter is None else self.filter(points, t)
            result = self.fitter.fit(smooth, t)
        except MessageError as exc:
            self.filter = saved  # a rejected frame leaves no trace in the filter
            self.rejections.reject(exc, self.what)
            return None
        if self._t0 is None:
            self._t0 = t
        self.figures.add(result.fit_us, result.residual, result.human_distance, result.ph_distance)
        joints = HandJoints(
            hand=self.primary, positions=result.q.tolist(), scenario="keypoints", side=self.config.ph_side
        )
        joints.scenario_time_s = t - self._t0  # [s] since the stream's first fitted frame
        lineage = joints.lineage
        lineage.source_seq = msg.header.seq
        lineage.source_stamp_ns = origin_stamp_ns(msg)
        return KeypointOutput(joints, self._fit_message(smooth, result, joints))

    def _points(self, msg: HandKeypoints) -> np.ndarray:
        """(21, 3) mediapipe21 points [m] of a frame, or `MessageError`."""
        layout = msg.layout or MEDIAPIPE21
        if layout not in LAYOUTS:
            raise MessageError("layout", f"layout {layout!r}: known layouts are {', '.join(LAYOUTS)}")
        side = msg.side or self.config.side
        if side != self.config.side:
            raise MessageError(
                "wrong_side",
                f"keypoints of the {side} hand on {self.keypoints_stream}, which carries the {self.config.side} "
                f"hand's (the {self.config.ph_side} PH's; --sides, --input-side)",
            )
        n = point_count(layout)
        values = msg.positions_m
        if len(values) != 3 * n:
            raise MessageError("point_count", f"{len(values)} coordinates, expected {3 * n} ({n} points of {layout})")
        if msg.confidence and len(msg.confidence) != n:
            raise MessageError("point_count", f"{len(msg.confidence)} confidences, expected {n} or none")
        return check_points(np.array(values).reshape(n, 3), layout)

    def _fit_message(self, points: np.ndarray, result, joints: HandJoints) -> KeypointFit:
        """The fit in the palm frame (a left hand mirrored, as the fit saw it: the right PH's palm frame, on
        either PH)."""
        left = self.config.side == "left"
        seen = mirror(points) if left else points
        fitted = mirror(result.fitted) if left else result.fitted
        origin, rotation = result.palm_origin, result.palm_rotation
        fit = KeypointFit(
            input=self.config.input,
            fit_us=result.fit_us,
            keypoints_m=to_palm(seen, origin, rotation).ravel().tolist(),
            fitted_m=to_palm(fitted, origin, rotation).ravel().tolist(),
            residual_m=result.residual.tolist(),
            human_distance_m=result.human_distance.tolist(),
            ph_distance_m=result.ph_distance.tolist(),
            calibrating=result.calibrating,
            side=self.config.ph_side,
        )
        fit.lineage.CopyFrom(joints.lineage)
        return fit

    def report(self, rejected: bool = True) -> str:
        """One line of what was fitted, for the service's last log line (`rejected`: with the rejections, which
        nodes that share theirs leave to one line)."""
        f = self.figures.figures()
        fit, res = f["fit_us"], f["residual_mm"]
        fmt = lambda v, spec: "-" if v is None else format(v, spec)  # noqa: E731
        rejections = f", rejected {dict(self.rejections.counts) or 'none'}" if rejected else ""
        return (
            f"{self.frames} keypoint frames, {self.figures.frames} fitted, {self.no_hand} without a hand"
            f"{rejections}; fit median {fmt(fit['median'], '.0f')} µs, residual median {fmt(res['median'], '.1f')} mm"
        )
