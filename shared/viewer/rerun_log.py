"""The Rerun logger of a handmap session: hands as their URDFs animated by joint vectors, and metrics as scalars.

This is the only module of handmap that imports `rerun` (pinned to 0.41: the named-frame transform API and the
`rerun.urdf` helpers used here changed in 0.28 and are still moving). Its caller, the metrics logger, decodes the
messages and calls one method per message; nothing here knows about Zenoh or protobuf.

Cost model (it runs beside a 1 kHz pipeline on two cores): a Rerun call costs 30–150 µs whatever it carries, so

* visuals (hand poses, fingertip targets) are decimated per hand to the viewer's rate (30 Hz by default): an
  update closer than 1/rate to the previous one of its kind and hand, in message time, is dropped before any work;
* a pose is one `send_columns` call of one Transform3D row per revolute joint, the frame names and joint origins
  being built once;
* scalars are buffered per series and sent as columns every `flush_period_s` or `flush_rows` rows;
* the per-call columns are Arrow arrays built directly from numpy and handed to `send_columns` through Rerun's
  public `ComponentBatchLike` / `TimeColumnLike` protocols: `rr.Transform3D.columns`, `rr.Scalars.columns` and
  `rr.TimeColumn` cost 10–40 µs each per call, the direct arrays 2–5 µs.

Timestamps are the messages' own (wall-clock [ns], `time.time_ns()` style) on the `time` timeline.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pyarrow as pa
import rerun as rr
import rerun.blueprint as rrb
import rerun.urdf as rru
from rerun.chunk import Chunk

from shared.errors import ParameterError
from shared.hands import HandKinematics
from shared.viewer import paths

log = logging.getLogger(__name__)

DRAIN_PERIOD_NS = 500_000_000  # how often the SDK is made to catch up with what was sent
DRAIN_TIMEOUT_S = 5.0
PRIMARY_COLOR = (230, 185, 150)  # the human hand
TARGET_COLORS = ((120, 160, 220), (140, 200, 140), (220, 170, 100), (185, 145, 220), (200, 200, 120))
TIP_TARGET_COLOR = (255, 60, 40)
TIP_TARGET_RADIUS = 0.005  # [m]
KEYPOINT_COLOR = (250, 210, 60)  # a tracker's keypoints
FITTED_COLOR = (40, 200, 230)  # the fitted model's points
KEYPOINT_OFFSET_X = -0.25  # [m] the keypoints' palm frame sits this far along x from the world origin (the PH's)
# (parent, child) point pairs of mediapipe21 drawn as bones (shared.human.layouts.BONES, without importing the fit)
KEYPOINT_BONES = tuple(
    [(0, b) for b in (1, 5, 9, 13, 17)] + [(r + k, r + k + 1) for r in (1, 5, 9, 13, 17) for k in range(3)]
)

# Rerun's URDF loader names each geometry entity after its primitive; the archetype that carries its color.
_GEOMETRY_ARCHETYPES = {
    "box": rr.Boxes3D,
    "cylinder": rr.Cylinders3D,
    "sphere": rr.Ellipsoids3D,
    "capsule": rr.Capsules3D,
}


class ViewerStats(NamedTuple):
    """Counts since the viewer was created."""

    visuals_logged: int  # pose and tip-target updates sent
    visuals_decimated: int  # pose and tip-target updates dropped by the rate limit
    scalar_rows: int  # scalar rows accepted (sent or pending)
    scalar_rows_pending: int  # rows buffered, not yet sent
    flushes: int  # scalar flushes that sent something
    calls_after_close: int  # log calls ignored because the viewer was closed


class _Times:
    """Message timestamps [ns] as a column of the `time` timeline (Rerun's `TimeColumnLike` protocol).

    `rr.TimeColumn(timestamp=...)` wants seconds or datetime64: integers in ns are taken for seconds, multiplied by
    1e9 and overflow with only a RuntimeWarning (and `rr.set_time(timestamp=int_ns)` raises).
    """

    __slots__ = ("ns",)

    def __init__(self, ns: np.ndarray):
        self.ns = ns  # (n,) int64 [ns]

    def timeline_name(self) -> str:
        return paths.TIMELINE

    def as_arrow_array(self) -> pa.Array:
        return pa.array(self.ns, type=pa.timestamp("ns"))


class _Batch:
    """A ready Arrow array as a component batch (Rerun's `ComponentBatchLike` protocol)."""

    __slots__ = ("array",)

    def __init__(self, array: pa.Array):
        self.array = array

    def as_arrow_array(self) -> pa.Array:
        return self.array


def _unit_offsets(n: int) -> np.ndarray:
    return np.arange(n + 1, dtype=np.int32)


def _prototype(columns: rr.ComponentColumnList) -> tuple[rr.ComponentDescriptor, pa.DataType]:
    (column,) = columns
    return column.component_descriptor(), column.component_batch.as_arrow_array().type


# Descriptors and Arrow types of the per-call components, from Rerun's own builders so that they match exactly.
_QUATERNION = _prototype(rr.Transform3D.columns(quaternion=np.zeros((1, 4))))
_POSITIONS = _prototype(rr.Points3D.columns(positions=np.zeros((1, 3))))
_SCALARS = _prototype(rr.Scalars.columns(scalars=np.zeros(1)))


def _column(descriptor: rr.ComponentDescriptor, array: pa.Array, offsets: np.ndarray) -> rr.ComponentColumn:
    return rr.ComponentColumn(descriptor, _Batch(array), offsets=offsets)


def _vectors(values: np.ndarray, value_type: pa.DataType) -> pa.Array:
    """(n, k) floats as an Arrow array of fixed-size lists of float32 (Rerun's Vec3D / quaternion layout)."""
    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).ravel(), type=pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, type=value_type)


def _quat_from_rpy(rpy: np.ndarray) -> np.ndarray:
    """(N, 3) URDF roll-pitch-yaw [rad] (R = Rz(yaw) Ry(pitch) Rx(roll)) to (N, 4) quaternions, xyzw."""
    cr, cp, cy = np.cos(rpy / 2).T
    sr, sp, sy = np.sin(rpy / 2).T
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=1,
    )


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Hamilton product a ⊗ b of (N, 4) xyzw quaternions."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=1,
    )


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


class _HandVisual:
    """What is built once per hand so that a pose update is a few numpy operations and one Rerun call."""

    def __init__(self, kin: HandKinematics, tree: rru.UrdfTree, period_ns: int):
        self.kin = kin
        self.name = kin.name
        joints = []
        for name in kin.full_joint_names:
            joint = tree.get_joint_by_name(name)
            if joint is None:  # HandKinematics checked the URDF: this would be a Rerun parser disagreement
                raise ParameterError(f"{kin.config.urdf}: Rerun's URDF parser does not see joint {name!r}")
            joints.append(joint)
        n = len(joints)
        axes = np.array([j.axis for j in joints], dtype=float)
        axes /= np.linalg.norm(axes, axis=1, keepdims=True)
        self.q_origin = _quat_from_rpy(np.array([j.origin_rpy for j in joints], dtype=float))  # (N, 4)
        # Joint rotation: q_origin ⊗ [axis sin(θ/2), cos(θ/2)] = cos(θ/2) q_origin + sin(θ/2) (q_origin ⊗ [axis, 0]).
        self.q_axis = _quat_mul(self.q_origin, np.hstack([axes, np.zeros((n, 1))]))
        self.translations = np.array([j.origin_xyz for j in joints], dtype=float)
        self.parent_frames = [paths.link_frame(self.name, j.parent_link) for j in joints]
        self.child_frames = [paths.link_frame(self.name, j.child_link) for j in joints]
        self.n_joints = n
        self.poses: list[tuple[int, np.ndarray]] = []  # (t_ns, (N, 4) quaternions) not yet sent
        self.targets: list[tuple[int, np.ndarray]] = []  # (t_ns, (F, 3)) not yet sent
        self.joints_path = paths.hand_joints(self.name)
        self.targets_path = paths.tip_targets(self.name)
        self.gains_path = paths.gains(self.name)
        self.pose_gate = _Decimator(period_ns)
        self.targets_gate = _Decimator(period_ns)

    def quaternions(self, q_full: np.ndarray) -> np.ndarray:
        half = 0.5 * q_full[:, None]
        return np.cos(half) * self.q_origin + np.sin(half) * self.q_axis

    def pose_columns(self, poses: list[tuple[int, np.ndarray]]) -> tuple[_Times, list]:
        """Rows of every joint for several poses: one Rerun chunk instead of one per pose."""
        k, n = len(poses), self.n_joints
        times = _Times(np.repeat(np.array([t for t, _ in poses], dtype=np.int64), n))
        quats = np.concatenate([qs for _, qs in poses])
        constant = rr.Transform3D.columns(
            translation=np.tile(self.translations, (k, 1)),
            parent_frame=self.parent_frames * k,
            child_frame=self.child_frames * k,
        )
        quaternions = _column(_QUATERNION[0], _vectors(quats, _QUATERNION[1]), _unit_offsets(k * n))
        return times, [*constant, quaternions]

    def target_columns(self, targets: list[tuple[int, np.ndarray]]) -> tuple[_Times, list]:
        f = len(self.kin.fingers)
        times = _Times(np.array([t for t, _ in targets], dtype=np.int64))
        points = np.concatenate([p for _, p in targets])
        offsets = np.arange(len(targets) + 1, dtype=np.int32) * f
        return times, [_column(_POSITIONS[0], _vectors(points, _POSITIONS[1]), offsets)]


class HandViewer:
    """Logs a handmap session to one Rerun recording: hands side by side, animated, and the session's metrics.

    `hands`: the primary hand (role "primary" in its hand.toml; the first hand if none says so) and the target
    hands, each placed with its hand frame aligned to the world axes, `spacing` [m] apart along x, in the order
    given. The URDF is shown by Rerun's own loader: our URDFs have collision geometry only (boxes, cylinders,
    spheres), which it draws as primitives attached to the link frames; joints move those frames.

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
        self.recording = recording
        self._period_ns = round(1e9 / visual_rate_hz)
        self._flush_period_ns = round(flush_period_s * 1e9)
        self._flush_rows = flush_rows
        self._lock = threading.Lock()
        self._closed = False

        primaries = [h for h in hands if h.config.role == "primary"]
        self.primary: str = (primaries[0] if primaries else hands[0]).name
        self._hands: dict[str, _HandVisual] = {}
        rec = recording
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        target_index = 0
        for i, kin in enumerate(hands):
            if kin.name == self.primary:
                color = PRIMARY_COLOR
            else:
                color = TARGET_COLORS[target_index % len(TARGET_COLORS)]
                target_index += 1
            self._hands[kin.name] = self._log_hand_model(kin, offset_x=i * spacing, color=color)

        # Per entity: (times, values, width): `width` scalars a row (one series each), flat in `values`.
        self._series: dict[str, tuple[list[int], list[float], int]] = {}
        self._named: set[str] = set()  # multi-series entities whose series names were logged
        self._pending = 0
        self._last_flush = self._last_drain = time.monotonic_ns()
        self._visuals_logged = self._visuals_decimated = 0
        self._scalar_rows = self._flushes = self._after_close = 0

    # --- static content ------------------------------------------------------------------------------------

    def _log_hand_model(self, kin: HandKinematics, *, offset_x: float, color: tuple[int, int, int]) -> _HandVisual:
        rec, name = self.recording, kin.name
        tree = rru.UrdfTree.from_file_path(
            kin.config.urdf,
            paths.HANDS.strip("/"),  # Rerun 0.41 takes the prefix as ONE path part ("a/b" becomes "a\/b")
            frame_prefix=paths.frame_prefix(name),
            static_transform_entity_path=paths.hand_tf_static(name),
        )
        # The loader names the hand's entities after the URDF's <robot name>; handmap names them after the hand.
        loader_root, root = f"{paths.HANDS}/{tree.name}", paths.hand(name)
        stream = tree.stream()
        if loader_root != root:
            stream = stream.map(lambda c: _rerooted(c, loader_root, root))
        rec.send_chunks(stream)

        for link in kin.urdf.links:
            for path in tree.get_collision_geometry_paths(link) + tree.get_visual_geometry_paths(link):
                kind = path.split("/")[-3] if path.count("/") >= 3 else ""
                archetype = _GEOMETRY_ARCHETYPES.get(kind)
                if archetype is not None:
                    rec.log(_reroot(path, loader_root, root), archetype.from_fields(colors=[color]), static=True)

        # world -> hand frame (axes aligned with the world, hands side by side) -> URDF root link.
        frame = kin.config.frame
        r_t = frame.rotation.T
        rec.send_columns(
            paths.hand_placement(name),
            indexes=[],  # no time column: static rows
            columns=rr.Transform3D.columns(
                translation=[[offset_x, 0.0, 0.0], -r_t @ frame.origin],
                mat3x3=[np.eye(3), r_t],
                parent_frame=[paths.WORLD_FRAME, paths.hand_frame(name)],
                child_frame=[paths.hand_frame(name), paths.link_frame(name, kin.urdf.root_link)],
            ),
        )
        hand_frame = rr.CoordinateFrame(paths.hand_frame(name))
        rec.log(
            paths.tip_targets(name),
            rr.Points3D.from_fields(colors=[TIP_TARGET_COLOR], radii=[TIP_TARGET_RADIUS], labels=list(kin.fingers)),
            hand_frame,
            static=True,
        )
        rec.log(
            paths.hand_label(name),
            rr.Points3D([[0.0, -0.04, 0.0]], labels=[kin.config.title or name], radii=[0.001], colors=[color]),
            hand_frame,
            static=True,
        )
        return _HandVisual(kin, tree, self._period_ns)

    # --- visuals -------------------------------------------------------------------------------------------

    @property
    def hand_names(self) -> tuple[str, ...]:
        return tuple(self._hands)

    def _hand(self, hand: str) -> _HandVisual:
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
            if not gate.admit(t_ns):
                self._visuals_decimated += 1
                return False
            self._visuals_logged += 1
            return True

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
        hv = self._hand(hand)
        if not self._admit(hv.pose_gate, t_ns):
            return False
        quaternions = hv.quaternions(hv.kin.full_positions(hv.kin.check(q)))
        with self._lock:
            hv.poses.append((int(t_ns), quaternions))
        self._flush_if_due()
        return True

    def log_targets(self, hand: str, t_ns: int, tip_targets: np.ndarray) -> bool:
        """Fingertip position targets (F, 3) [m] in the hand's hand frame, fingers in hand.toml order."""
        hv = self._hand(hand)
        if not self._admit(hv.targets_gate, t_ns):
            return False
        targets = np.asarray(tip_targets, dtype=float)
        if targets.shape != (len(hv.kin.fingers), 3):
            raise ParameterError(f"{hand}: tip targets have shape {targets.shape}, expected ({len(hv.kin.fingers)}, 3)")
        with self._lock:
            hv.targets.append((int(t_ns), targets.copy()))
        self._flush_if_due()
        return True

    # --- scalars -------------------------------------------------------------------------------------------

    def _add_scalars(self, t_ns: int, path: str, values: Sequence[float], names: Sequence[str] | None = None) -> None:
        """One row of `len(values)` series on one entity: several series per entity make one Rerun chunk per flush
        instead of one per series (Rerun keeps a few hundred bytes to kilobytes per chunk until the file closes)."""
        now = time.monotonic_ns()
        with self._lock:
            if self._closed:
                self._after_close += 1
                return
            buf = self._series.get(path)
            if buf is None:
                buf = self._series[path] = ([], [], len(values))
            elif len(values) != buf[2]:
                raise ParameterError(f"{path}: {len(values)} values, this series has {buf[2]}")
            buf[0].append(int(t_ns))
            buf[1].extend(float(v) for v in values)
            self._pending += len(values)
            self._scalar_rows += len(values)
            due = self._pending >= self._flush_rows or now - self._last_flush >= self._flush_period_ns
            name_it = names is not None and path not in self._named
            if name_it:
                self._named.add(path)
        if name_it:
            self.recording.log(path, rr.SeriesLines(names=list(names)), static=True)
        if due:
            self.flush()

    def _flush_if_due(self) -> None:
        with self._lock:
            due = time.monotonic_ns() - self._last_flush >= self._flush_period_ns
        if due:
            self.flush()

    def log_gains(self, hand: str, t_ns: int, k: Sequence[float] | np.ndarray) -> None:
        """Transition gain k [1] per finger (F,), hand.toml order: 0 = joint mapping, 1 = Cartesian."""
        hv = self._hand(hand)
        if len(k) != len(hv.kin.fingers):
            raise ParameterError(f"{hand}: {len(k)} gains, expected one per finger ({len(hv.kin.fingers)})")
        self._add_scalars(t_ns, hv.gains_path, k, hv.kin.fingers)

    def log_latencies(self, t_ns: int, us: dict[str, float]) -> None:
        """Latency [µs] of each stage of one command (e.g. source_to_mapper, ..., end_to_end), one row."""
        stages = tuple(us)
        self._add_scalars(t_ns, paths.latencies(stages), list(us.values()), stages)

    def log_rate(self, stream: str, t_ns: int, hz: float) -> None:
        """Achieved rate [Hz] of a stream."""
        self._add_scalars(t_ns, paths.rate(stream), [hz])

    # --- keypoint input ------------------------------------------------------------------------------------

    def log_keypoints(self, t_ns: int, points: np.ndarray, fitted: np.ndarray) -> bool:
        """A tracker's keypoints as the fit saw them and the person-scaled PH model's points at the fitted angles,
        both (21, 3) [m] mediapipe21 in the palm frame (the PH hand frame's axes), drawn `KEYPOINT_OFFSET_X` beside
        the hands: points, bones, fitted points. Decimated like the hands; returns whether it was logged."""
        if not hasattr(self, "_keypoint_gate"):
            self._keypoint_gate = _Decimator(self._period_ns)
            self._log_keypoint_statics()
        if not self._admit(self._keypoint_gate, t_ns):
            return False
        points, fitted = np.asarray(points, dtype=float), np.asarray(fitted, dtype=float)
        times = [_Times(np.array([t_ns], dtype=np.int64))]
        rec = self.recording
        rec.send_columns(
            paths.KEYPOINT_POINTS, indexes=times, columns=rr.Points3D.columns(positions=points).partition([len(points)])
        )
        bones = [points[[a, b]] for a, b in KEYPOINT_BONES]
        rec.send_columns(
            paths.KEYPOINT_BONES, indexes=times, columns=rr.LineStrips3D.columns(strips=bones).partition([len(bones)])
        )
        rec.send_columns(
            paths.KEYPOINT_FITTED, indexes=times, columns=rr.Points3D.columns(positions=fitted).partition([len(fitted)])
        )
        return True

    def _log_keypoint_statics(self) -> None:
        rec, frame = self.recording, rr.CoordinateFrame(paths.KEYPOINT_FRAME)
        rec.log(
            paths.KEYPOINT_PLACEMENT,
            rr.Transform3D(
                translation=[KEYPOINT_OFFSET_X, 0.0, 0.0],
                parent_frame=paths.WORLD_FRAME,
                child_frame=paths.KEYPOINT_FRAME,
            ),
            static=True,
        )
        rec.log(
            paths.KEYPOINT_POINTS, rr.Points3D.from_fields(colors=[KEYPOINT_COLOR], radii=[0.004]), frame, static=True
        )
        rec.log(
            paths.KEYPOINT_BONES,
            rr.LineStrips3D.from_fields(colors=[KEYPOINT_COLOR], radii=[0.0015]),
            frame,
            static=True,
        )
        rec.log(
            paths.KEYPOINT_FITTED, rr.Points3D.from_fields(colors=[FITTED_COLOR], radii=[0.003]), frame, static=True
        )

    def log_fit_residual(self, t_ns: int, median_mm: float, max_mm: float) -> None:
        """One frame's fit residual [mm]: median and max over the points the fit matches."""
        self._add_scalars(t_ns, paths.FIT_RESIDUAL, [median_mm, max_mm], ("median", "max"))

    def flush(self) -> int:
        """Send every buffered scalar row now; returns the number of rows sent.

        Called by the scalar methods when a batch is due; call it periodically when messages may stop arriving.
        """
        with self._lock:
            batches = [(path, ts, vs, width) for path, (ts, vs, width) in self._series.items() if ts]
            self._series = {}
            self._pending = 0
            self._last_flush = time.monotonic_ns()
            visuals = []
            for hv in self._hands.values():
                if hv.poses:
                    visuals.append((hv.joints_path, *hv.pose_columns(hv.poses)))
                    hv.poses = []
                if hv.targets:
                    visuals.append((hv.targets_path, *hv.target_columns(hv.targets)))
                    hv.targets = []
            if batches or visuals:
                self._flushes += 1
        for path, times, columns in visuals:
            self.recording.send_columns(path, indexes=[times], columns=columns)
        for path, ts, vs, width in batches:
            offsets = np.arange(len(ts) + 1, dtype=np.int32) * width
            values = _column(_SCALARS[0], pa.array(vs, type=pa.float64()), offsets)
            self.recording.send_columns(path, indexes=[_Times(np.array(ts, dtype=np.int64))], columns=[values])
        now = time.monotonic_ns()
        if now - self._last_drain >= DRAIN_PERIOD_NS:
            # Wait for Rerun's own threads to write what was sent: on a busy machine (the logger runs niced) they
            # fall behind and the SDK's queue would grow without bound; waiting here moves the backlog to the
            # logger's own inbox, which its status reports.
            self._last_drain = now
            self.recording.flush(timeout_sec=DRAIN_TIMEOUT_S)
        return sum(len(vs) for _, _, vs, _ in batches)

    # --- lifetime ------------------------------------------------------------------------------------------

    @property
    def stats(self) -> ViewerStats:
        with self._lock:
            return ViewerStats(
                self._visuals_logged,
                self._visuals_decimated,
                self._scalar_rows,
                self._pending,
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


def _reroot(path: str, old: str, new: str) -> str:
    return new + path[len(old) :] if path == old or path.startswith(old + "/") else path


def _rerooted(chunk: Chunk, old: str, new: str) -> Chunk:
    path = _reroot(chunk.entity_path, old, new)
    return chunk if path == chunk.entity_path else chunk.with_entity_path(path)


# --- sink and blueprint ------------------------------------------------------------------------------------


def add_sink_arguments(parser: argparse.ArgumentParser) -> None:
    """Rerun's standard sink flags: --headless --connect --serve --url --save --stdout.

    With none of --connect/--serve/--url/--save/--stdout, `start_recording` saves to its default .rrd path (a
    service never spawns a viewer: there may be no display); --url alone implies --connect.
    """
    rr.script_add_args(parser)


def default_blueprint() -> rrb.Blueprint:
    """The hands in 3D on the left; gains, latencies and rates as time series on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="hands", origin="/", contents=[f"{paths.HANDS}/**", f"{paths.KEYPOINTS}/**"]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="transition gain k", origin=paths.GAINS),
                rrb.TimeSeriesView(name="fit residual [mm]", origin=paths.FIT),
                rrb.TimeSeriesView(name="latency [µs]", origin=paths.LATENCY),
                rrb.TimeSeriesView(name="rate [Hz]", origin=paths.RATES),
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=False,
    )


def start_recording(
    args: argparse.Namespace,
    application_id: str,
    default_save: str | Path,
    *,
    recording_id: str | None = None,
    blueprint: rrb.BlueprintLike | None = None,
) -> rr.RecordingStream:
    """Open the recording and its sink from the flags of `add_sink_arguments` (`rr.script_setup`).

    `recording_id`: share one between processes to log into the same recording. Returns the recording (also made
    Rerun's global recording by `script_setup`).
    """
    sink = argparse.Namespace(**vars(args))
    if sink.url and not (sink.connect or sink.serve or sink.stdout or sink.save):
        sink.connect = True
    if not (sink.connect or sink.serve or sink.stdout or sink.save):
        sink.save = str(default_save)
    if sink.save:
        Path(sink.save).parent.mkdir(parents=True, exist_ok=True)
    rec = rr.script_setup(
        sink,
        application_id,
        recording_id=recording_id,
        default_blueprint=blueprint if blueprint is not None else default_blueprint(),
    )
    log.info("rerun recording %s (%s): %s", application_id, rec.get_recording_id(), _sink_description(sink))
    return rec


def _sink_description(sink: argparse.Namespace) -> str:
    # The precedence of rr.script_setup.
    if sink.stdout:
        return "streaming to stdout"
    if sink.serve:
        return "serving gRPC and a web viewer"
    if sink.connect:
        return f"connected to {sink.url or 'the default viewer address'}"
    return f"saving to {sink.save}"
