"""The Rerun side of handmap: hands animated from joint vectors, the scenario's object and contacts, and the
session's metrics as scalars.

The only package that imports `rerun`. One job per module:

- `paths`: every entity path and frame name written (the entity tree is documented there);
- `viewer`: `HandViewer`, what the metrics logger calls per message (decimation, buffering, sending);
- `hand_model`: a hand's URDF as Rerun's loader draws it, placed in the world, and its poses as columns;
- `scene`: what is drawn in a hand's frame besides it: targets, the object, contacts;
- `keypoints`: a tracker's keypoints and the fitted model's points beside the hands;
- `series`: scalar rows buffered per entity, their names and colours, latency percentiles;
- `columns`: Arrow columns for `send_columns`, built straight from numpy;
- `blueprint`: the default layout, framing the hands from their extents;
- `recording`, `sinks`: Rerun's sink flags, the recording they open, a session's viewer on it.
"""

from shared.apps.viewer import paths
from shared.apps.viewer.blueprint import SceneLayout, default_blueprint
from shared.apps.viewer.recording import add_sink_arguments, start_recording
from shared.apps.viewer.viewer import HandViewer, ViewerStats

__all__ = [
    "HandViewer",
    "SceneLayout",
    "ViewerStats",
    "add_sink_arguments",
    "default_blueprint",
    "paths",
    "start_recording",
]
