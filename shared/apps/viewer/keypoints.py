"""A tracker's keypoints and the fitted PH model's points, drawn beside the hands in their palm frame."""

from __future__ import annotations

import numpy as np
import rerun as rr

from shared.apps.viewer import columns, paths
from shared.apps.viewer.blueprint import Bounds

KEYPOINT_COLOR = (250, 210, 60)  # a tracker's keypoints
FITTED_COLOR = (40, 200, 230)  # the fitted model's points
KEYPOINT_OFFSET_X = -0.25  # [m] the keypoints' palm frame sits this far along x from the world origin (the PH's)
KEYPOINT_REACH = 0.2  # [m] how far from their wrist the points of a hand can be (for framing the view)
# (parent, child) point pairs of mediapipe21 drawn as bones (shared.models.human.layouts.BONES)
KEYPOINT_BONES = tuple(
    [(0, b) for b in (1, 5, 9, 13, 17)] + [(r + k, r + k + 1) for r in (1, 5, 9, 13, 17) for k in range(3)]
)


def log_statics(rec: rr.RecordingStream) -> None:
    frame = rr.CoordinateFrame(paths.KEYPOINT_FRAME)
    rec.log(
        paths.KEYPOINT_PLACEMENT,
        rr.Transform3D(
            translation=[KEYPOINT_OFFSET_X, 0.0, 0.0], parent_frame=paths.WORLD_FRAME, child_frame=paths.KEYPOINT_FRAME
        ),
        static=True,
    )
    rec.log(paths.KEYPOINT_POINTS, rr.Points3D.from_fields(colors=[KEYPOINT_COLOR], radii=[0.004]), frame, static=True)
    rec.log(
        paths.KEYPOINT_BONES, rr.LineStrips3D.from_fields(colors=[KEYPOINT_COLOR], radii=[0.0015]), frame, static=True
    )
    rec.log(paths.KEYPOINT_FITTED, rr.Points3D.from_fields(colors=[FITTED_COLOR], radii=[0.003]), frame, static=True)


def log_frame(rec: rr.RecordingStream, t_ns: int, start_ns: int, points: np.ndarray, fitted: np.ndarray) -> None:
    """(21, 3) [m] keypoints and fitted points, mediapipe21, palm frame: points, bones, fitted points, at message
    stamp `t_ns` [ns] of a session started at `start_ns` [ns]."""
    times = columns.times([t_ns]).indexes(start_ns)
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


def bounds() -> Bounds:
    """The world box [m] the keypoints can fill: their wrist at `KEYPOINT_OFFSET_X`, fingers towards +y."""
    r = KEYPOINT_REACH
    return Bounds(np.array([KEYPOINT_OFFSET_X - r / 2, -0.05, -r / 2]), np.array([KEYPOINT_OFFSET_X + r / 2, r, r / 2]))
