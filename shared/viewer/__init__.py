"""The Rerun side of handmap: hands animated from joint vectors, and the session's metrics as scalars.

The only package that imports `rerun`; `paths` names every entity and frame it writes.
"""

from shared.viewer import paths
from shared.viewer.rerun_log import HandViewer, ViewerStats, add_sink_arguments, default_blueprint, start_recording

__all__ = ["HandViewer", "ViewerStats", "add_sink_arguments", "default_blueprint", "paths", "start_recording"]
