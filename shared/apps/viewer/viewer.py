"""`HandViewer`: a handmap session into one Rerun recording — hands animated from joint vectors, what the mapper
aimed at, the scenario's object and contacts, and the session's metrics as scalars.

Its caller, the metrics logger, decodes the messages and calls one method per message; nothing here knows about
Zenoh or protobuf. Rerun is pinned to 0.41 (the named-frame transform API and the `rerun.urdf` helpers changed in
0.28 and are still moving).

Cost model (it runs beside a 1 kHz pipeline on two cores): a Rerun call costs 30–150 µs whatever it carries, so

* visuals (poses, targets, contacts, keypoints) are decimated per hand and kind to the viewer's rate (30 Hz by
  default): an update closer than 1/rate to the previous one of its kind and hand, in message time, is dropped
  before any work;
* visuals and scalars are buffered and sent as columns (`shared.apps.viewer.columns`), one call per entity, every
  `flush_period_s` or `flush_rows` scalars: a pose is one Transform3D row per revolute joint, the frame names and
  joint origins built once (`shared.apps.viewer.hand_model`).

Timestamps are the messages' own (wall-clock [ns], `time.time_ns()` style) on the `time` timeline, and the same
stamps as durations since the session's first message on the `session` timeline, which the plots show in seconds.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import rerun as rr

from shared.apps.viewer import keypoints, paths, scene, series
from shared.apps.viewer.blueprint import SceneLayout, default_blueprint
from shared.apps.viewer.hand_model import PRIMARY_COLOR, TARGET_COLORS, HandModel
from shared.core.errors import ParameterError
from shared.models.hands import HandKinematics

log = logging.getLogger(__name__)

DRAIN_PERIOD_NS = 500_000_000  # how often the SDK is made to catch up with what was sent
DRAIN_TIMEOUT_S = 5.0
PERCENTILE_WINDOW_NS = 500_000_000  # latency percentiles over each 0.5 s of messages
TOUCH_STEP = 0.7  # [lane] how far a finger's touching line steps up from its lane (below the next one)
END_TO_END = "end_to_end"  # the stage whose percentiles are drawn (the last stage when a row has no such one)


# [m] where the left side's first hand (its PH) sits along x: beyond the keypoints' place (`keypoints.py`,
# -0.25 m), so that a keypoint view of either side has room beside the right PH.
LEFT_START_X = -0.5


class ViewerStats(NamedTuple):
    """Counts since the viewer was created."""

    visuals_logged: int  # pose, target, contact and keypoint updates sent
    visuals_decimated: int  # such updates dropped by the rate limit
    scalar_rows: int  # scalars accepted (sent or pending)
    scalar_rows_pending: int  # scalars buffered, not yet sent
    flushes: int  # flushes that sent something
    calls_after_close: int  # log calls ignored because the viewer was closed


class _Decimator:
    """Passes an update when it is at least `period_ns` (in message time) from the previous one passed."""

    __slots__ = ("last_ns", "period_ns")

    def __init__(self, period_ns: int):
        self.period_ns = period_ns
        self.last_ns: int | None = None

    def admit(self, t_ns: int) -> bool:
        # abs(): a clock that jumps back (a replay restarting) must not blank the view until it catches up.
        if self.last_ns is not None and abs(t_ns - self.last_ns) < self.period_ns:
            return False
        self.last_ns = t_ns
        return True


class _HandState:
    """A hand's model, its decimation gates and its visual rows not yet sent."""

    def __init__(self, model: HandModel, period_ns: int):
        self.model = model
        self.kin = model.kin
        self.fingers = tuple(model.kin.fingers)
        self.pose_gate = _Decimator(period_ns)
        self.targets_gate = _Decimator(period_ns)
        self.contacts_gate = _Decimator(period_ns)
        self.poses: list[tuple[int, np.ndarray]] = []  # (t_ns, (N, 4) quaternions)
        self.targets: list[scene.PointRow] = []
        self.contacts: list[scene.PointRow] = []
        self.self_contacts: list[scene.PointRow] = []
        self.gains_style = series.Style(
            tuple(f"{model.name} {f}" for f in self.fingers), series.palette(len(self.fingers))
        )
        self.force_style = self.gains_style
        self.gains_path = paths.gains(model.name)
        self.force_path = paths.contact_force(model.name)
        self.touching_path = paths.touching(model.name)
        self.lanes = np.arange(len(self.fingers), dtype=float)  # finger i's touching line rests at i
        self.object: tuple | None = None  # the object shown, as log_object's arguments


class _LatencyPlan:
    """Where one hand's (or the session's) stage latencies go, how they are named, and their percentile window."""

    COLORS = ((44, 160, 44), (255, 127, 14), (214, 39, 40), (148, 103, 189))  # p50, p90, p99, max

    def __init__(self, hand: str | None, stages: tuple[str, ...]):
        prefix = "" if hand is None else f"{hand} "
        self.path = paths.latencies(stages, hand)
        self.style = series.Style(tuple(prefix + s for s in stages))
        names = tuple(f"{prefix}end-to-end {n}" for n in series.Percentiles.NAMES)
        self.typical_path, self.worst_path = paths.latency_typical(hand), paths.latency_worst(hand)
        self.typical_style = series.Style(names[:2], self.COLORS[:2])
        self.worst_style = series.Style(names[2:], self.COLORS[2:])
        self.window = series.Percentiles(PERCENTILE_WINDOW_NS)


class HandViewer:
    """Logs a handmap session to one Rerun recording: hands side by side, animated, and the session's metrics.

    `hands`: the primary hands (role "primary" in their hand.toml: the right and, in a two-side session, the left;
    the first hand if none says so) and the target hands, each placed with its hand frame aligned to the world
    axes, `spacing` [m] apart along x, in the order given: the right side's from x = 0 on, the left side's, where
    there are any, from one spacing beyond the keypoints' place (x < 0) the other way, so that a person's two hands
    and their robot hands stand apart as the person's hands do. `hand_sides`: the PH side each target hand follows
    (its objects are its side's scenario's; a hand not in it: its own side).
    `keypoints`: frame the keypoint views too from the start (else the view is re-framed at the first
    keypoints). `blueprint`: send the default blueprint planned for these hands (`shared.apps.viewer.blueprint`).
    `session_start_ns` [ns]: the message stamp at 0 s of the `session` timeline; None: the first stamp logged.

    Thread-safe: the message callbacks of several subscriptions may call it concurrently.
    """

    def __init__(
        self,
        hands: Sequence[HandKinematics],
        recording: rr.RecordingStream,
        *,
        spacing: float = 0.25,
        visual_rate_hz: float = 30.0,
        flush_period_s: float = 0.1,
        flush_rows: int = 2000,
        keypoints: bool = False,
        blueprint: bool = True,
        session_start_ns: int | None = None,
        hand_sides: dict[str, str] | None = None,
    ):
        if not hands:
            raise ParameterError("HandViewer needs at least one hand")
        names = [h.name for h in hands]
        if len(set(names)) != len(names):
            raise ParameterError(f"HandViewer: hand names must be distinct, got {names}")
        if not visual_rate_hz > 0:
            raise ParameterError(f"visual_rate_hz must be > 0, got {visual_rate_hz}")
        if not flush_period_s >= 0:
            raise ParameterError(f"flush_period_s must be >= 0, got {flush_period_s}")
        if flush_rows < 1:
            raise ParameterError(f"flush_rows must be >= 1, got {flush_rows}")
        self.recording = rec = recording
        self._period_ns = round(1e9 / visual_rate_hz)
        self._flush_period_ns = round(flush_period_s * 1e9)
        self._flush_rows = flush_rows
        self._lock = threading.Lock()
        self._closed = False
        self._start_ns = session_start_ns

        primaries = [h for h in hands if h.config.role == "primary"]
        self.primary: str = (primaries[0] if primaries else hands[0]).name
        self.primaries = {h.name for h in primaries} | {self.primary}
        self._sides = {h.name: (hand_sides or {}).get(h.name, h.config.side) for h in hands}
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._hands: dict[str, _HandState] = {}
        target_index = 0
        placed = {"right": 0, "left": 0}  # hands placed on each side so far
        for kin in hands:
            if kin.name in self.primaries:
                color = PRIMARY_COLOR
            else:
                color = TARGET_COLORS[target_index % len(TARGET_COLORS)]
                target_index += 1
            side = kin.config.side
            i, placed[side] = placed[side], placed[side] + 1
            offset_x = i * spacing if side == "right" else LEFT_START_X - i * spacing
            model = HandModel(kin, rec, offset_x=offset_x, color=color)
            scene.log_hand_statics(rec, kin.name)
            self._hands[kin.name] = _HandState(model, self._period_ns)

        self._scalars = series.ScalarBuffer()
        self._latency_plans: dict[tuple[str | None, tuple[str, ...]], _LatencyPlan] = {}
        self._keypoint_gate: _Decimator | None = None
        self._send_blueprint = blueprint
        self._keypoints_framed = keypoints
        if blueprint:
            rec.send_blueprint(default_blueprint(self.layout(keypoints)))
        self._last_flush = self._last_drain = time.monotonic_ns()
        self._visuals_logged = self._visuals_decimated = 0
        self._scalar_rows = self._flushes = self._after_close = 0

    # --- layout --------------------------------------------------------------------------------------------

    @property
    def hand_names(self) -> tuple[str, ...]:
        return tuple(self._hands)

    def side_of(self, hand: str) -> str:
        """The PH side a hand of the view follows (a primary hand: its own)."""
        return self._sides[hand]

    def layout(self, with_keypoints: bool = False) -> SceneLayout:
        """The hands' names and where they are: what the default blueprint frames."""
        models = [h.model for h in self._hands.values()]
        bounds = models[0].bounds()
        for m in models[1:]:
            bounds = bounds.union(m.bounds())
        if with_keypoints:
            bounds = bounds.union(keypoints.bounds())
        targets = tuple(n for n in self._hands if n not in self.primaries)
        fingers = max((len(self._hands[n].fingers) for n in targets), default=5)
        return SceneLayout(self.primary, targets, bounds, with_keypoints, fingers)

    # --- visuals -------------------------------------------------------------------------------------------

    def _hand(self, hand: str) -> _HandState:
        try:
            return self._hands[hand]
        except KeyError:
            raise ParameterError(f"hand {hand!r} is not shown by this viewer; it shows {list(self._hands)}") from None

    def _admit(self, gate: _Decimator, t_ns: int) -> bool:
        """False when closed or decimated (counted), True when the update must be logged."""
        with self._lock:
            if self._closed:
                self._after_close += 1
                return False
            self._note_start(t_ns)
            if not gate.admit(t_ns):
                self._visuals_decimated += 1
                return False
            self._visuals_logged += 1
            return True

    def _note_start(self, t_ns: int) -> int:
        """The session's start [ns], the first stamp logged unless given (call with the lock held)."""
        if self._start_ns is None:
            self._start_ns = int(t_ns)
        return self._start_ns

    @property
    def session_start_ns(self) -> int | None:
        """The message stamp [ns] at 0 s of the `session` timeline (None until something is logged)."""
        return self._start_ns

    def log_primary(self, t_ns: int, q: np.ndarray) -> bool:
        """The primary hand's pose: actuated joint vector `q` (nq,) [rad], message time `t_ns` [ns].

        Returns whether it was logged (False: decimated, or the viewer is closed).
        """
        return self.log_target(self.primary, t_ns, q)

    def log_target(self, hand: str, t_ns: int, q: np.ndarray) -> bool:
        """A hand's pose: its actuated joint vector `q` (nq,) [rad] in canonical order at message time `t_ns` [ns].

        Coupled joints follow their drivers. One Transform3D row per revolute joint, all in one call. The rate
        limit comes first: `q` is checked (`JointVectorError`) only when the update is logged.
        """
        hs = self._hand(hand)
        if not self._admit(hs.pose_gate, t_ns):
            return False
        quaternions = hs.model.quaternions(hs.kin.full_positions(hs.kin.check(q)))
        with self._lock:
            hs.poses.append((int(t_ns), quaternions))
        self._flush_if_due()
        return True

    def log_targets(
        self, hand: str, t_ns: int, tip_targets: np.ndarray, k: Sequence[float] | np.ndarray | None = None
    ) -> bool:
        """Fingertip position targets (F, 3) [m] in the hand's hand frame, fingers in hand.toml order. With the
        gains `k` (F,), only the targets of fingers with k > 0 are drawn (a joint-mapped finger has none); a row of
        none clears the targets."""
        hs = self._hand(hand)
        if not self._admit(hs.targets_gate, t_ns):
            return False
        targets = np.asarray(tip_targets, dtype=float)
        f = len(hs.fingers)
        if targets.shape != (f, 3):
            raise ParameterError(f"{hand}: tip targets have shape {targets.shape}, expected ({f}, 3)")
        if k is not None and len(k) != f:
            raise ParameterError(f"{hand}: {len(k)} gains with the tip targets, expected {f}")
        row = scene.target_row(t_ns, hs.fingers, targets, k, hs.gains_style.colors or ())
        with self._lock:
            hs.targets.append(row)
        self._flush_if_due()
        return True

    def log_contacts(
        self,
        hand: str,
        t_ns: int,
        tip_positions: np.ndarray,
        touching: Sequence[Sequence[str]],
        normal_force_n: Sequence[float] | np.ndarray,
        self_contacts: Sequence[tuple[str, str, float, np.ndarray]] = (),
    ) -> bool:
        """A simulated hand's contacts: fingertip positions (F, 3) [m] in its hand frame, what each finger touches
        (other fingers, "palm", an object's name) and its contact normal force [N]; its links in contact with each
        other (link a, link b, depth [m], position (3,) [m] hand frame). The force of every state goes to
        `/contact_force/<hand>` and whether each tip touches anything to `/touching/<hand>` (a lane per finger, so
        that a thumb-index touch, which carries no object force, shows as both lines stepping up); the touching
        tips and the self-contacts are drawn, decimated like the poses."""
        hs = self._hand(hand)
        f = len(hs.fingers)
        force = np.asarray(normal_force_n, dtype=float)
        tips = np.asarray(tip_positions, dtype=float)
        if tips.shape != (f, 3) or len(touching) != f or force.shape != (f,):
            raise ParameterError(
                f"{hand}: contacts for {tips.shape} tips, {len(touching)} touching lists, {force.shape} forces; "
                f"expected one per finger ({f})"
            )
        self._add_scalars(t_ns, hs.force_path, force, hs.force_style)
        touches = np.array([bool(t) for t in touching], dtype=float)
        self._add_scalars(t_ns, hs.touching_path, hs.lanes + TOUCH_STEP * touches, hs.gains_style)
        if not self._admit(hs.contacts_gate, t_ns):
            return False
        row = scene.contact_row(t_ns, hs.fingers, tips, [list(t) for t in touching], force)
        own = scene.self_contact_row(t_ns, self_contacts)
        with self._lock:
            hs.contacts.append(row)
            hs.self_contacts.append(own)
        self._flush_if_due()
        return True

    def log_object(
        self,
        hand: str,
        t_ns: int,
        shape: str | None,
        position: Sequence[float] | np.ndarray | None = None,
        radius: float = 0.0,
        length: float = 0.0,
    ) -> bool:
        """The scenario's object where the simulator of `hand` has it, from `t_ns` on: `shape` "sphere" or
        "cylinder" (axis along the hand frame's x), centre `position` (3,) [m] in the hand frame, `radius` [m],
        `length` [m]; None removes it. Logged only when it changes; returns whether it did."""
        hs = self._hand(hand)
        placed: tuple[str, tuple[float, ...], float, float] | None = None
        if shape is not None:
            if position is None:
                raise ParameterError(f"{hand}: a {shape} object needs a position")
            placed = (shape, tuple(float(v) for v in position), float(radius), float(length))
        with self._lock:
            if self._closed:
                self._after_close += 1
                return False
            start_ns = self._note_start(t_ns)
            if placed == hs.object:
                return False
            hs.object = placed
        scene.log_object(self.recording, hand, t_ns, start_ns, *(placed or (None,)))
        return True

    # --- scalars -------------------------------------------------------------------------------------------

    def _add_scalars(
        self, t_ns: int, path: str, values: Sequence[float] | np.ndarray, style: series.Style | None = None
    ) -> None:
        """One row of `len(values)` series on one entity: several series per entity make one Rerun chunk per flush
        instead of one per series (Rerun keeps a few hundred bytes to kilobytes per chunk until the file closes)."""
        now = time.monotonic_ns()
        with self._lock:
            if self._closed:
                self._after_close += 1
                return
            self._note_start(t_ns)
            self._scalars.add(path, t_ns, values)
            self._scalar_rows += len(values)
            due = self._scalars.pending >= self._flush_rows or now - self._last_flush >= self._flush_period_ns
            style_it = style is not None and self._scalars.needs_style(path)
        if style_it and style is not None:  # (style_it implies a style)
            self.recording.log(path, style.archetype(), static=True)
        if due:
            self.flush()

    def _flush_if_due(self) -> None:
        with self._lock:
            due = time.monotonic_ns() - self._last_flush >= self._flush_period_ns
        if due:
            self.flush()

    def log_gains(self, hand: str, t_ns: int, k: Sequence[float] | np.ndarray) -> None:
        """Transition gain k [1] per finger (F,), hand.toml order: 0 = joint mapping, 1 = Cartesian. The series are
        named "<hand> <finger>", a colour per finger."""
        hs = self._hand(hand)
        if len(k) != len(hs.fingers):
            raise ParameterError(f"{hand}: {len(k)} gains, expected one per finger ({len(hs.fingers)})")
        self._add_scalars(t_ns, hs.gains_path, k, hs.gains_style)

    def log_latencies(self, t_ns: int, us: dict[str, float], hand: str | None = None) -> None:
        """Latency [µs] of each stage of one command (e.g. source_to_mapper, ..., end_to_end), one row, for the
        commands of `hand` (None: of the session); the end-to-end one also into percentiles per 0.5 s (p50 / p90 and
        p99 / max, two entities so that a spike in one does not flatten the other's axis)."""
        stages = tuple(us)
        plan = self._latency_plans.get((hand, stages))
        if plan is None:  # paths checked and styles built once per hand and set of stages
            plan = self._latency_plans[(hand, stages)] = _LatencyPlan(hand, stages)
        self._add_scalars(t_ns, plan.path, list(us.values()), plan.style)
        with self._lock:
            closed = plan.window.add(int(t_ns), float(us.get(END_TO_END, us[stages[-1]])))
        if closed is not None:
            self._add_scalars(closed[0], plan.typical_path, closed[1][:2], plan.typical_style)
            self._add_scalars(closed[0], plan.worst_path, closed[1][2:], plan.worst_style)

    def log_rate(self, stream: str, t_ns: int, hz: float) -> None:
        """Achieved rate [Hz] of a stream (its key below the session, e.g. `th/allegro/state`)."""
        self._add_scalars(t_ns, paths.rate(stream), [hz], series.Style((stream,)))

    # --- keypoint input ------------------------------------------------------------------------------------

    def log_keypoints(self, t_ns: int, points: np.ndarray, fitted: np.ndarray) -> bool:
        """A tracker's keypoints as the fit saw them and the person-scaled PH model's points at the fitted angles,
        both (21, 3) [m] mediapipe21 in the palm frame (the PH hand frame's axes), drawn beside the hands: points,
        bones, fitted points. Decimated like the hands; returns whether it was logged."""
        with self._lock:
            first = self._keypoint_gate is None
            if first:
                self._keypoint_gate = _Decimator(self._period_ns)
        if first:
            keypoints.log_statics(self.recording)
            if self._send_blueprint and not self._keypoints_framed:
                self.recording.send_blueprint(default_blueprint(self.layout(with_keypoints=True)))
                self._keypoints_framed = True
        assert self._keypoint_gate is not None  # (made by the first call)
        if not self._admit(self._keypoint_gate, t_ns):
            return False
        assert self._start_ns is not None  # (noted by _admit)
        keypoints.log_frame(
            self.recording, t_ns, self._start_ns, np.asarray(points, dtype=float), np.asarray(fitted, dtype=float)
        )
        return True

    def log_fit_residual(self, t_ns: int, median_mm: float, max_mm: float) -> None:
        """One frame's fit residual [mm]: median and max over the points the fit matches."""
        self._add_scalars(t_ns, paths.FIT_RESIDUAL, [median_mm, max_mm], series.Style(("median", "max")))

    # --- sending -------------------------------------------------------------------------------------------

    def flush(self) -> int:
        """Send every buffered row now; returns the number of scalars sent.

        Called by the log methods when a batch is due; call it periodically when messages may stop arriving.
        """
        with self._lock:
            batches = self._scalars.take()
            self._last_flush = time.monotonic_ns()
            visuals = []
            for name, hs in self._hands.items():
                if hs.poses:
                    visuals.append((paths.hand_joints(name), *hs.model.pose_columns(hs.poses)))
                    hs.poses = []
                if hs.targets:
                    visuals.append((paths.tip_targets(name), *scene.point_columns(hs.targets)))
                    hs.targets = []
                if hs.contacts:
                    visuals.append((paths.hand_contacts(name), *scene.point_columns(hs.contacts)))
                    hs.contacts = []
                if hs.self_contacts:
                    visuals.append((paths.hand_self_contacts(name), *scene.point_columns(hs.self_contacts)))
                    hs.self_contacts = []
            if batches or visuals:
                self._flushes += 1
            start_ns = self._start_ns or 0  # (set by the first row buffered: nothing is sent before it)
        rec = self.recording
        for path, times, columns in visuals:
            rec.send_columns(path, indexes=times.indexes(start_ns), columns=columns)
        for batch in batches:
            series.send(rec, batch, start_ns)
        now = time.monotonic_ns()
        if now - self._last_drain >= DRAIN_PERIOD_NS:
            # Wait for Rerun's own threads to write what was sent: on a busy machine (the logger runs niced) they
            # fall behind and the SDK's queue would grow without bound; waiting here moves the backlog to the
            # logger's own inbox, which its status reports.
            self._last_drain = now
            rec.flush(timeout_sec=DRAIN_TIMEOUT_S)
        return sum(len(b.values) for b in batches)

    # --- lifetime ------------------------------------------------------------------------------------------

    @property
    def stats(self) -> ViewerStats:
        with self._lock:
            return ViewerStats(
                self._visuals_logged,
                self._visuals_decimated,
                self._scalar_rows,
                self._scalars.pending,
                self._flushes,
                self._after_close,
            )

    def close(self, timeout_s: float = 10.0) -> None:
        """Send what is buffered, flush the recording and close its sinks (an .rrd file is then complete).

        Idempotent; later log calls are ignored and counted in `stats.calls_after_close`.
        """
        self.flush()
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self.recording.flush(timeout_sec=timeout_s)
        self.recording.disconnect()

    def __enter__(self) -> HandViewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
