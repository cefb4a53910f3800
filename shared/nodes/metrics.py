"""The metrics logger's logic: every message of a session into the session's figures (latency per stage, rates,
jitter, gaps, the mapping's quality) and, decimated, into the Rerun views."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from shared.algorithms.fitting.fit import FITTED_POINTS
from shared.algorithms.simulation.scenarios import grasp_object
from shared.core.errors import MessageError
from shared.models.hands.registry import hand_locations
from shared.nodes.base import Envelope, Rejections
from shared.nodes.figures.session import SessionMetrics
from shared.wire.messages import HandJoints, HandState, KeypointFit, MappingInfo, decode, has_header
from shared.wire.transport.keys import Keys

# What a person can see: the views (poses, targets, gains, latencies) at most 60 Hz per hand and kind, and the
# mapping's quality and tip-gap figures (forward kinematics per frame) over mapped frames sampled at 50 Hz, so
# that the logger's cost follows these rates, not the command rate. Latencies, rates, jitter, gaps: every message.
VIEW_RATE_HZ = 60.0
SCORE_RATE_HZ = 50.0
RATE_LOG_PERIOD_NS = 1_000_000_000  # each stream's rate is its own series (a Rerun chunk each per flush): 1 Hz
RATE_WINDOW_NS = 2_000_000_000  # a logged rate is over the stream's last 2 s
RATE_RETRY_NS = 100_000_000  # no stream with two samples yet: the rates are tried again this much later


class MetricsNode:
    """`on_message(key, payload, received_ns)` for each message in arrival order (or `on_batch` for a stream's run
    of them); `summary(files)` at the end.

    `viewer` (a `shared.apps.viewer.HandViewer`, or None for figures only) may be attached once it is open."""

    def __init__(
        self,
        keys: Keys,
        requested: dict[str, float],
        primary: str,
        rejections: Rejections | None = None,
        log: logging.Logger | None = None,
        hands: list[str] | None = None,
        score_rate_hz: float | None = None,
        view_rate_hz: float | None = None,
        mode: str | None = None,
    ):
        """`hands`: the target hands as the graph gives them (names, or folders of hands given by path), so that
        the messages' hand names find their hands. `score_rate_hz`: the mapping's quality and tip-gap figures over
        mapped frames sampled at this rate (SessionMetrics `score_period_ns`); `view_rate_hz`: what goes to the
        viewer per hand and kind (poses, targets, gains, latencies) at most at this rate, in message time. None:
        every message (the summary's latencies, rates, jitter and gaps cover every message either way). `mode`: the
        graph's mapping (None: each hand's own), where the simulators place the cylinder's rod."""
        self.keys = keys
        self.log = log or logging.getLogger("handmap.metrics")
        self.rejections = rejections or Rejections(self.log)
        self.metrics = SessionMetrics(
            keys,
            requested,
            primary=primary,
            hands=hand_locations(hands or []),
            score_period_ns=round(1e9 / score_rate_hz) if score_rate_hz else 0,
        )
        self._view_period_ns = round(1e9 / view_rate_hz) if view_rate_hz else 0
        self._last_view: dict[tuple, int] = {}
        # A `shared.apps.viewer` SessionViewer (a layer above this one: duck-typed here), or None.
        self.viewer: Any = None
        self._last_rates_ns: int | None = None
        self._scenario: dict[str, str] = {}  # per PH side: the scenario whose object the viewer shows
        self.mode = mode

    def attach_viewer(self, viewer) -> None:
        self.viewer = viewer

        def on_receipt(hand: str, t_ns: int, values: dict[str, int]) -> None:
            if not self._view_due(("latency", hand), t_ns):
                return
            viewer.log_latencies(t_ns, {stage: ns / 1e3 for stage, ns in values.items()}, hand=hand)

        self.metrics.on_receipt = on_receipt

    subscribes = ("**",)

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> tuple[Envelope, ...]:
        """Every input (its payload's bytes, or the message) into the figures and the views, received at `now_ns`;
        nothing out."""
        for envelope in inputs:
            message = envelope.message  # (lock-step passes the messages themselves)
            payload = message if isinstance(message, bytes) else message.SerializeToString()
            self.on_batch(self.keys.key(envelope.stream), [payload], now_ns)
        return ()

    def on_message(self, key: str, payload: bytes, received_ns: int) -> None:
        self.on_batch(key, [payload], received_ns)

    def on_batch(self, key: str, payloads: list[bytes], received_ns: int) -> None:
        """A stream's messages in order (a publisher's batch, as the observer receives the command-rate streams, or
        one message): each decoded and into the figures (what does not decode, or fails its figures, is rejected,
        the others taken); the newest to the viewer (a batch spans at most 10 ms, a view shows 60 Hz)."""
        kind = self.keys.message_type(key)
        if kind is None or not has_header(kind):  # type: ignore[arg-type]  # (see `decode`: a class is hashable)
            return
        messages = []
        for payload in payloads:
            try:
                messages.append(decode(payload, kind))
            except MessageError as exc:
                self.rejections.reject(exc, f"message on {key}")
        if not messages:
            return
        for failure in self.metrics.add_batch(key, messages, received_ns):
            self.rejections.reject(
                MessageError("unprocessable", f"{type(failure).__name__}: {failure}"), f"message on {key}"
            )
        if self.viewer is None:
            return
        try:
            self._show(messages[-1])
            self._log_rates_if_due(received_ns)
        except Exception as exc:  # a view failing must not end the logger: count it, go on
            self.rejections.reject(MessageError("unprocessable", f"{type(exc).__name__}: {exc}"), f"message on {key}")

    def _view_due(self, what: tuple, t_ns: int) -> bool:
        """Whether `what` (kind, hand) is due in the viewer at message time `t_ns` (always, without a view rate)."""
        if not self._view_period_ns:
            return True
        last = self._last_view.get(what)
        if last is not None and abs(t_ns - last) < self._view_period_ns:
            return False
        self._last_view[what] = t_ns
        return True

    def _show(self, message) -> None:
        """Hands, targets and gains to Rerun (the viewer decimates the visuals to its own rate). Hands the viewer
        was not opened with are skipped."""
        viewer = self.viewer
        if isinstance(message, KeypointFit):
            self._show_fit(message)
            return
        if isinstance(message, HandJoints) and message.scenario != self._scenario.get(message.side or "right"):
            self._show_objects(message.side or "right", message.scenario, message.header.stamp_ns)
        if getattr(message, "hand", None) not in viewer.hand_names:
            return
        kind = type(message).__name__
        t_view = message.lineage.source_stamp_ns if isinstance(message, MappingInfo) else message.header.stamp_ns
        if not self._view_due((kind, message.hand), t_view):
            return
        if isinstance(message, HandJoints | HandState):
            viewer.log_target(message.hand, message.header.stamp_ns, np.array(message.positions))
        if isinstance(message, HandState) and message.fingers:
            fingers = message.fingers
            tips = np.array([[f.tip_position.x, f.tip_position.y, f.tip_position.z] for f in fingers])
            forces = [f.normal_force_n for f in fingers]
            touching = [list(f.touching) for f in fingers]
            own = [
                (c.link_a, c.link_b, c.depth_m, np.array([c.position.x, c.position.y, c.position.z]))
                for c in message.self_contacts
            ]
            viewer.log_contacts(message.hand, message.header.stamp_ns, tips, touching, forces, own)
        elif isinstance(message, MappingInfo):
            t = message.lineage.source_stamp_ns
            k = [f.k for f in message.fingers]
            viewer.log_gains(message.hand, t, k)
            targets = np.array([[f.target.x, f.target.y, f.target.z] for f in message.fingers])
            viewer.log_targets(message.hand, t, targets, k)

    def _show_objects(self, side: str, scenario: str, t_ns: int) -> None:
        """The scenario of the `side` PH's frames: its object where each target hand that follows that side has its
        simulator place it (`SimNode.place`, the same `grasp_object`), from the first primary frame of the scenario
        on. The first placement of a scenario costs up to a second (then cached); a hand the placement fails for
        shows none."""

        self._scenario[side] = scenario
        for hand in self.viewer.hand_names:
            if hand in self.viewer.primaries or self.viewer.side_of(hand) != side:
                continue
            try:
                obj = grasp_object(scenario, hand, mode=self.mode)
            except Exception as exc:  # a view must not end the logger: say it, show nothing
                self.log.warning("no %s object shown for %s: %s: %s", scenario, hand, type(exc).__name__, exc)
                obj = None
            if obj is None:
                self.viewer.log_object(hand, t_ns, None)
            else:
                self.viewer.log_object(hand, t_ns, obj.shape, obj.position, obj.radius, obj.length)

    def _show_fit(self, fit: KeypointFit) -> None:
        """The keypoints and the fitted model's points beside the hands, and the residual, on the keypoints' time."""
        t = fit.lineage.source_stamp_ns or fit.header.stamp_ns
        if len(fit.keypoints_m) == 63 and len(fit.fitted_m) == 63:
            self.viewer.log_keypoints(t, np.reshape(fit.keypoints_m, (21, 3)), np.reshape(fit.fitted_m, (21, 3)))
        if len(fit.residual_m) == 21:
            residual_mm = np.asarray(fit.residual_m)[FITTED_POINTS] * 1e3
            self.viewer.log_fit_residual(t, float(np.median(residual_mm)), float(residual_mm.max()))

    def _log_rates_if_due(self, now_ns: int) -> None:
        if self._last_rates_ns is None:
            self._last_rates_ns = now_ns - RATE_LOG_PERIOD_NS + 1_000_000_000  # the first rates after a second
        if now_ns - self._last_rates_ns >= RATE_LOG_PERIOD_NS:
            # Until a stream has two samples, again a little later: not at every message, where a logger that is
            # behind would spend what it needs to catch up.
            logged = self.log_rates(now_ns)
            self._last_rates_ns = now_ns if logged else now_ns - RATE_LOG_PERIOD_NS + RATE_RETRY_NS

    def log_rates(self, now_ns: int) -> bool:
        """Each stream's rate over the session's last 2 s to the viewer at `now_ns`; whether any stream had one.
        The window is on the messages' own stamps, ending at the newest of any stream: a logger seconds behind the
        session (a backlog after a pause of the machine) still shows the rates the streams had then."""
        streams = [(name, st) for name, st in self.metrics.streams.items() if st.recent]
        if not streams:
            return False
        start = max(st.recent[-1] for _, st in streams) - RATE_WINDOW_NS
        logged = False
        for name, st in streams:
            window = np.asarray(st.recent)
            window = window[window > start]
            if window.size > 1:
                self.viewer.log_rate(name, now_ns, (window.size - 1) / ((window[-1] - window[0]) / 1e9))
                logged = True
        return logged

    def summary(self, files: dict[str, str | None]) -> dict:
        return self.metrics.summary(files)
