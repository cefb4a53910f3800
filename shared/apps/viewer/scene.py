"""What is drawn in a hand's frame besides the hand: its fingertip targets, the scenario's object and the
contacts, as rows that `HandViewer` batches into one Rerun call per entity per flush.

Rows have a varying number of points (only the fingers with k > 0 have a target, only touching fingers a contact),
so positions, radii and labels go as columns cut at per-row offsets; a row of no points clears the entity.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import rerun as rr

from shared.apps.viewer import columns, paths
from shared.core.errors import ParameterError

TIP_TARGET_RADIUS = 0.004  # [m] a little smaller than a fingertip, so the tip reaching it covers it
OBJECT_COLOR = (150, 110, 70, 170)  # brown, translucent: the fingers inside it stay visible
CONTACT_COLOR = (60, 230, 90)
CONTACT_RADIUS = 0.006  # [m] at no force
CONTACT_RADIUS_PER_N = 0.002  # [m/N]
CONTACT_RADIUS_MAX = 0.014  # [m]
SELF_CONTACT_COLOR = (230, 30, 30)  # red: a finger against another or the palm is what a real hand must not do
SELF_CONTACT_RADIUS = 0.004  # [m] at no depth (+ the depth)
# Quaternion (xyzw) turning Rerun's cylinder axis (z) onto the hand frame's x, as the simulator places its rods.
CYLINDER_ALONG_X = (0.0, 0.7071067811865476, 0.0, 0.7071067811865476)


class PointRow(NamedTuple):
    """One update of a points entity: (m, 3) positions [m] in the hand frame, (m,) radii [m] or None, m labels,
    (m, 3) 0–255 colours or None (the entity's static colour)."""

    t_ns: int
    positions: np.ndarray
    radii: np.ndarray | None
    labels: list[str]
    colors: np.ndarray | None = None


def log_hand_statics(rec: rr.RecordingStream, hand_name: str) -> None:
    """The styles and the frame of a hand's targets, contacts and object, once."""
    frame = rr.CoordinateFrame(paths.hand_frame(hand_name))
    rec.log(
        paths.tip_targets(hand_name),
        rr.Points3D.from_fields(radii=[TIP_TARGET_RADIUS], show_labels=True),  # each labelled with its finger
        frame,
        static=True,
    )
    rec.log(
        paths.hand_contacts(hand_name),
        rr.Points3D.from_fields(colors=[CONTACT_COLOR], show_labels=False),
        frame,
        static=True,
    )
    rec.log(
        paths.hand_self_contacts(hand_name),
        rr.Points3D.from_fields(colors=[SELF_CONTACT_COLOR], show_labels=False),
        frame,
        static=True,
    )
    rec.log(paths.hand_object(hand_name), frame, static=True)


def point_columns(rows: list[PointRow]) -> tuple[columns.Times, list]:
    """Several updates as one chunk: positions, labels and (where the rows have them) radii."""
    offsets = columns.offsets_of([len(r.positions) for r in rows])
    positions = np.concatenate([r.positions for r in rows]).reshape(-1, 3)
    labels = [label for r in rows for label in r.labels]
    cols = [columns.POSITIONS.vectors(positions, offsets), columns.LABELS.texts(labels, offsets)]
    if rows[0].radii is not None:
        cols.append(columns.RADII.floats(np.concatenate([r.radii for r in rows]).astype(np.float32), offsets))
    if rows[0].colors is not None:
        # (rows of one entity all have colours or none)
        packed = columns.packed_rgba(
            np.concatenate([np.reshape(r.colors, (-1, 3)) for r in rows if r.colors is not None])
        )
        cols.append(columns.COLORS.floats(packed, offsets))
    return columns.times([r.t_ns for r in rows]), cols


def target_row(
    t_ns: int,
    fingers: tuple[str, ...],
    targets: np.ndarray,
    k: Sequence[float] | np.ndarray | None,
    colors: Sequence[tuple[int, int, int]],
) -> PointRow:
    """The targets that mean something: those of fingers with k > 0 (a k = 0 finger is joint-mapped and the mapper
    sends (0, 0, 0), which would put a dot in the palm). Each is labelled with its finger and drawn in its finger's
    `colors` entry (the colour of its gain line), unlike the hand's own tips."""
    shown = np.ones(len(fingers), dtype=bool) if k is None else np.asarray(k, dtype=float) > 0
    rgb = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)[shown]
    return PointRow(int(t_ns), targets[shown], None, [f for f, s in zip(fingers, shown) if s], rgb)


def contact_row(
    t_ns: int, fingers: tuple[str, ...], tips: np.ndarray, touching: list[list[str]], force_n: np.ndarray
) -> PointRow:
    """A dot on each fingertip that touches something, larger with the normal force; labelled with what it touches
    (shown on hover)."""
    on = np.array([bool(t) for t in touching], dtype=bool)
    radii = np.minimum(CONTACT_RADIUS + CONTACT_RADIUS_PER_N * np.asarray(force_n, dtype=float), CONTACT_RADIUS_MAX)
    labels = [f"{finger} – {', '.join(t)} ({f:.2f} N)" for finger, t, f, o in zip(fingers, touching, force_n, on) if o]
    return PointRow(int(t_ns), tips[on], radii[on], labels)


def self_contact_row(t_ns: int, contacts: Sequence[tuple[str, str, float, np.ndarray]]) -> PointRow:
    """A dot where two of the hand's links touch each other, larger the deeper (contacts: link a, link b, depth [m],
    position (3,) [m] hand frame); labelled with the links and the depth (shown on hover)."""
    depth = np.array([c[2] for c in contacts], dtype=float)
    positions = np.array([c[3] for c in contacts], dtype=float).reshape(-1, 3)
    radii = np.minimum(SELF_CONTACT_RADIUS + depth, CONTACT_RADIUS_MAX)
    labels = [f"{a} – {b} ({d * 1e3:.2f} mm deep)" for a, b, d, _ in contacts]
    return PointRow(int(t_ns), positions, radii, labels)


def log_object(
    rec: rr.RecordingStream,
    hand_name: str,
    t_ns: int,
    start_ns: int,
    shape: str | None,
    position: np.ndarray | None = None,
    radius: float = 0.0,
    length: float = 0.0,
) -> None:
    """The scenario's object in the hand frame from `t_ns` on: a sphere, a cylinder along the hand frame's x, or
    nothing (`shape` None), stamped `t_ns` [ns] of a session started at `start_ns` [ns]. Whatever was there before is
    cleared just before."""
    path = paths.hand_object(hand_name)
    columns.set_time(rec, int(t_ns) - 1, start_ns)
    rec.log(path, rr.Clear(recursive=False))
    if shape is None:
        rec.reset_time()
        return
    columns.set_time(rec, t_ns, start_ns)
    centre = [np.asarray(position, dtype=float)]
    if shape == "sphere":
        rec.log(path, rr.Ellipsoids3D(centers=centre, half_sizes=[[radius] * 3], colors=[OBJECT_COLOR]))
    elif shape == "cylinder":
        rec.log(
            path,
            rr.Cylinders3D(
                centers=centre, lengths=[length], radii=[radius], quaternions=[CYLINDER_ALONG_X], colors=[OBJECT_COLOR]
            ),
        )
    else:
        rec.reset_time()
        raise ParameterError(f"object shape {shape!r}: expected sphere or cylinder")
    rec.reset_time()
