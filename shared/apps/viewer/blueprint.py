"""The default layout of a session's recording, planned so that one look answers: do the tips meet, how fast is
it, is anything late.

Left, the 3-D view framing every hand side by side from the start (its eye placed from the hands' extents): hands,
fingertip targets (k > 0 only), the scenario's object and the contacts. Right, over the last 10 s of session
seconds: each target hand's gains and which of its tips touch something (named "<hand> <finger>", a colour per
finger; the object's normal force in a tab behind, since a tip-to-tip touch carries none), end-to-end latency
percentiles per 0.5 s (p50 / p90 beside p99 / max, so rare spikes do not flatten typical values; every command's
stage latencies are in a second tab), and the data streams' rates (the 1 Hz status streams left out of the
legend). The side panels start collapsed and the legends sit where the lines are not.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import rerun.blueprint as rrb

from shared.apps.viewer import paths

SCALAR_WINDOW_S = 10.0  # [s] how much history the time series show, behind the time cursor
VIEW_FOV_Y = math.radians(55.0)  # Rerun's default vertical field of view of a 3-D eye
SCENE_BACKGROUND = (28, 30, 36)  # the 3-D view's: solid and dark, so that every hand colour stands out the same
COLUMN_SHARES = (3, 2)  # the 3-D view's and the plots' shares of the window's width
# [width / height] the 3-D view's: 3/5 of a 16:9 window's width, its full height less the collapsed time panel
VIEW_ASPECT = 1.0
EYE_DIRECTION = (0.0, -0.5, 1.0)  # from the scene's centre: above the palms (z), tilted towards the wrists (-y)


class Bounds(NamedTuple):
    """An axis-aligned box in the world [m]: (3,) lower and upper corners."""

    lower: np.ndarray
    upper: np.ndarray

    def union(self, other: Bounds) -> Bounds:
        return Bounds(np.minimum(self.lower, other.lower), np.maximum(self.upper, other.upper))

    @staticmethod
    def of(points: np.ndarray, margin: float = 0.0) -> Bounds:
        """The box around (n, 3) points, grown by `margin` [m] on every side."""
        return Bounds(np.asarray(points).min(axis=0) - margin, np.asarray(points).max(axis=0) + margin)


class SceneLayout(NamedTuple):
    """What the blueprint frames and lists: the hands' names (primary first) and where they are in the world."""

    primary: str
    targets: tuple[str, ...]
    bounds: Bounds
    keypoints: bool = False
    fingers: int = 5  # the most fingers of any target hand: the touching plots' lanes


def eye_for(bounds: Bounds) -> rrb.EyeControls3D:
    """An orbital eye that sees all of `bounds`: looking at its centre from `EYE_DIRECTION`, far enough that the
    box's bounding sphere fits the narrower field of view."""
    lower, upper = np.asarray(bounds.lower, float), np.asarray(bounds.upper, float)
    centre = 0.5 * (lower + upper)
    radius = 0.5 * float(np.linalg.norm(upper - lower))
    half_fov = 0.5 * min(VIEW_FOV_Y, 2 * math.atan(VIEW_ASPECT * math.tan(VIEW_FOV_Y / 2)))
    distance = radius / math.tan(half_fov)  # the sphere's silhouette just inside: the box's corners are not all on it
    direction = np.asarray(EYE_DIRECTION, float) / np.linalg.norm(EYE_DIRECTION)
    return rrb.EyeControls3D(
        kind=rrb.Eye3DKind.Orbital,
        position=centre + distance * direction,
        look_target=centre,
        eye_up=(0.0, 0.0, 1.0),
    )


def _recent() -> rrb.VisibleTimeRange:
    return rrb.VisibleTimeRange(
        paths.SESSION_TIMELINE,
        start=rrb.TimeRangeBoundary.cursor_relative(seconds=-SCALAR_WINDOW_S),
        end=rrb.TimeRangeBoundary.cursor_relative(),
    )


# The 0/1 plots (gains, touching) get headroom above their data for the legend, drawn there: it covers no line.
GAIN_RANGE = (-0.05, 1.8)  # [1] k spans 0..1; a legend of five fingers fits above
LEGEND_ABOVE = rrb.Corner2D.RightTop
LEGEND_BELOW = rrb.Corner2D.RightBottom  # autoscaled plots: the lines' newest values are rarely at their minimum


def _series(
    name: str,
    origin: str,
    contents: list[str] | None = None,
    legend: rrb.Corner2D = LEGEND_BELOW,
    **kwargs,
) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(
        name=name,
        origin=origin,
        contents=contents or "$origin/**",
        time_ranges=[_recent()],
        plot_legend=rrb.PlotLegend(corner=legend, visible=True),
        **kwargs,
    )


def touching_range(n_fingers: int) -> tuple[float, float]:
    """The touching plot's y range [lane]: one lane per finger, and room above the top one for the legend."""
    return (-0.3, n_fingers + 2.5)


def default_blueprint(layout: SceneLayout | None = None) -> rrb.Blueprint:
    """The 3-D view on the left, the time series on the right; without a layout, no planned eye and one gain and
    touching view for all hands. Titles are short so that they fit a plot a fifth of a window wide."""
    scene = [f"{paths.HANDS}/**"]
    if layout is None or layout.keypoints:
        scene.append(f"{paths.KEYPOINTS}/**")
    spatial = rrb.Spatial3DView(
        name="hands",
        origin="/",
        contents=scene,
        eye_controls=None if layout is None else eye_for(layout.bounds),
        background=rrb.Background(kind=rrb.BackgroundKind.SolidColor, color=SCENE_BACKGROUND),
    )
    targets = layout.targets if layout is not None else ()
    gain_axis = rrb.ScalarAxis(range=GAIN_RANGE)
    gains = [_series(f"k {hand}", paths.gains(hand), legend=LEGEND_ABOVE, axis_y=gain_axis) for hand in targets] or [
        _series("k", paths.GAINS, legend=LEGEND_ABOVE, axis_y=gain_axis)
    ]
    touch_axis = rrb.ScalarAxis(range=touching_range(layout.fingers if layout is not None else 5))
    # Each hand's touching lanes, its object's normal force in a tab behind: a tip-to-tip touch carries no force.
    contact = rrb.Horizontal(
        *[
            rrb.Tabs(
                _series(f"touching {hand}", paths.touching(hand), legend=LEGEND_ABOVE, axis_y=touch_axis),
                _series(f"force {hand} [N]", paths.contact_force(hand)),
                active_tab=0,
            )
            for hand in targets
        ]
        or [
            rrb.Tabs(
                _series("touching", paths.TOUCHING, legend=LEGEND_ABOVE, axis_y=touch_axis),
                _series("force [N]", paths.CONTACT_FORCE),
                active_tab=0,
            )
        ]
    )
    latency = rrb.Horizontal(
        rrb.Tabs(
            _series("p50/p90 [µs]", paths.LATENCY_TYPICAL),
            _series("stages [µs]", paths.LATENCY_STAGES),
            active_tab=0,
        ),
        _series("p99/max [µs]", paths.LATENCY_WORST),
    )
    rates = _series("rates [Hz]", paths.RATES, [f"{paths.RATES}/**", f"- {paths.STATUS_RATES}/**"])
    health: list[rrb.Container | rrb.View] = [latency, rates]
    if layout is None or layout.keypoints:
        health.append(_series("fit [mm]", paths.FIT))
    right = rrb.Vertical(rrb.Horizontal(*gains), contact, rrb.Horizontal(*health))
    # The blueprint and selection panels closed: the 3-D view and the plots share the whole window.
    return rrb.Blueprint(
        rrb.Horizontal(spatial, right, column_shares=list(COLUMN_SHARES)),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=paths.SESSION_TIMELINE),
    )
