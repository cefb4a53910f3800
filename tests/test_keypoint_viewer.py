"""The keypoint views: a keypoint session's messages through the metrics logger's node into an .rrd, read back
with Rerun's own reader — keypoints (points and bones) and the fitted model's points beside the hands, decimated
to the viewer's rate, and every frame's fit residual as a time series."""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
from rerun.chunk import RrdReader

from shared.apps.viewer import HandViewer, add_sink_arguments, paths, start_recording
from shared.models.hands import load_hand
from shared.nodes.keypoints import KeypointConfig, KeypointNode, keypoints_message
from shared.nodes.metrics import MetricsNode
from shared.wire.messages import Stamper
from shared.wire.transport.keys import Keys

DATA = Path(__file__).resolve().parent / "data" / "human" / "keypoints_mediapipe.npz"
T0 = 1_800_000_000_000_000_000  # [ns]
PERIOD = 1_000_000  # [ns] 1 kHz keypoints: far above the viewer's 30 Hz, so decimation shows
FRAMES = 300


def test_keypoints_fit_and_residual_are_drawn_and_decimated(tmp_path: Path) -> None:
    with np.load(DATA) as z:
        points = z["world_landmarks_m"][:FRAMES]
    keys = Keys("v")
    rrd = tmp_path / "session.rrd"
    parser = argparse.ArgumentParser()
    add_sink_arguments(parser)
    rec = start_recording(parser.parse_args([]), "handmap_test_keypoints", rrd)
    metrics = MetricsNode(keys, {}, "paradigmatic")
    metrics.attach_viewer(HandViewer([load_hand("paradigmatic"), load_hand("allegro")], rec))
    node, stamper = KeypointNode(KeypointConfig(input="file")), Stamper("source")
    fits = 0
    for i, p in enumerate(points):
        t = T0 + i * PERIOD
        msg = keypoints_message(p, "right", t)
        stamper.stamp(msg, t)
        metrics.on_message(keys.ph_keypoints, msg.SerializeToString(), t)
        out = node.on_keypoints(msg, t)
        for key, m in ((keys.ph_joints, out.joints), (keys.ph_fit, out.fit)):
            stamper.stamp(m, t + 1000)
            metrics.on_message(key, m.SerializeToString(), t)
        fits += 1
    metrics.viewer.close()
    assert metrics.rejections.total == 0
    rows: dict[str, int] = defaultdict(int)
    scalars: dict[str, int] = defaultdict(int)
    for chunk in RrdReader(rrd).stream().to_chunks():
        if chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        rows[chunk.entity_path] += batch.num_rows
        for name in batch.schema.names:
            if name.lower().endswith("scalars"):
                scalars[chunk.entity_path] += len(batch.column(name).flatten())
    span_s = (FRAMES - 1) * PERIOD / 1e9
    for path in (paths.KEYPOINT_POINTS, paths.KEYPOINT_BONES, paths.KEYPOINT_FITTED):
        # One row per 1/30 s of message time (the hands' decimation), not one per frame.
        assert 1 <= rows[path] <= span_s * 30 + 2, (path, rows[path])
    assert scalars[paths.FIT_RESIDUAL] == 2 * fits  # median and max of every frame
    entities = set(RrdReader(rrd).store().schema().entity_paths())
    assert {paths.KEYPOINT_PLACEMENT, paths.hand_joints("paradigmatic")} <= entities
