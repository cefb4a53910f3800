"""The report's figures as PNG files (matplotlib, Agg canvas; no pyplot, so no global state or display needed).

- gains: k of every non-thumb finger over the tip-to-tip motion, a panel per hand and mapping (the paper's Fig. 4);
- metrics: the four metrics as grouped bars, hands × mappings (Fig. 6);
- hands_<hand>_<mapping>: line drawings of the TH link chains at the contact and grasp moments (Fig. 5);
- sweep: the two tip-to-tip metrics against r_in, r_out and s on one hand, a row per metric from 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import matplotlib as mpl
import numpy as np
from matplotlib.figure import Figure
from matplotlib.layout_engine import ConstrainedLayoutEngine
from matplotlib.lines import Line2D
from matplotlib.ticker import MaxNLocator

from shared.apps.evaluation.chains import finger_chains, palm_outline
from shared.apps.evaluation.metrics import METRICS, UNITS
from shared.models.hands import HandKinematics

if TYPE_CHECKING:
    from matplotlib.typing import RcKeyType

FINGER_COLORS = {"thumb": "#9467bd", "index": "#1f77b4", "middle": "#ff7f0e", "ring": "#2ca02c", "little": "#d62728"}
MAPPING_COLORS = {"distance": "#1f77b4", "workspace": "#2ca02c", "joint": "#9467bd", "cartesian": "#ff7f0e"}
OBJECT_COLOR = "#8c564b"  # brown
COMMAND_COLOR = "#888888"
DPI = 150  # [dots per inch]: the figures are 1800-2700 px wide, for a page at 300 dpi or a screen
METRIC_TITLES = {
    "joint_error_cartesian_phase": "joint error while k = 1 (tip-to-tip)",
    "cartesian_error_joint_phase": "Cartesian error while k = 0 (tip-to-tip)",
    "sphere_cartesian_error": "Cartesian error at the sphere grasp",
    "cylinder_joint_error": "joint error at the cylinder grasp",
}
METRIC_UNITS = {"rad": "rad", "-": "normalised, -"}
BASE_FONT: dict[RcKeyType, Any] = {"font.size": 9, "axes.titlesize": 9, "axes.labelsize": 9, "legend.fontsize": 8}


def _figure(width: float, height: float) -> Figure:
    """A figure of `width` × `height` [in] with constrained layout (nothing clipped, titles included)."""
    fig = Figure(figsize=(width, height), layout="constrained")
    engine = fig.get_layout_engine()
    assert isinstance(engine, ConstrainedLayoutEngine)  # (layout="constrained")
    engine.set(h_pad=0.06, w_pad=0.06)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, format="png")
    return path


def _finger_handles(fingers: Sequence[str]) -> list[Line2D]:
    return [Line2D([], [], color=FINGER_COLORS.get(f, "black"), lw=2, label=f) for f in fingers]


def gains_figure(
    series: dict[tuple[str, str], dict[str, Any]], hands: Sequence[str], mappings: Sequence[str], path: Path
) -> Path:
    """`series[(hand, mapping)]`: {"fingers", "t" (N,) [s], "k" (N, F), "k_reference" (N, F)}."""
    rows, cols = len(hands), len(mappings)
    with mpl.rc_context(BASE_FONT):
        fig = _figure(max(11.0, 3.6 * cols + 0.4), max(3.6, 2.1 * rows + 1.1))
        axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
        fingers: list[str] = []
        dashed = False
        for r, hand in enumerate(hands):
            for c, mapping in enumerate(mappings):
                ax = axes[r][c]
                s = series.get((hand, mapping))
                if s is None:
                    ax.set_axis_off()
                    continue
                baseline = mapping not in ("distance", "workspace")
                dashed |= baseline
                for j, finger in enumerate(s["fingers"]):
                    if finger == "thumb":
                        continue
                    if finger not in fingers:
                        fingers.append(finger)
                    color = FINGER_COLORS.get(finger, "black")
                    ax.plot(s["t"], s["k"][:, j], color=color, lw=1.4)
                    if baseline:
                        ax.plot(s["t"], s["k_reference"][:, j], color=color, lw=0.9, ls="--", alpha=0.7)
                ax.set_ylim(-0.05, 1.05)
                ax.yaxis.set_major_locator(MaxNLocator(3))
                ax.grid(alpha=0.3)
                ax.set_title(f"{hand} · {mapping}" + (" (baseline)" if baseline else ""))
                if c == 0:
                    ax.set_ylabel("gain k [-]")
                if r == rows - 1:
                    ax.set_xlabel("time [s]")
        handles = _finger_handles(fingers)
        if dashed:
            handles.append(
                Line2D([], [], color="black", lw=0.9, ls="--", label="distance-based k (baselines' windows)")
            )
        fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)
        fig.suptitle(
            "Transition gain k of each finger over the tip-to-tip motion\n(the thumb meets each finger in turn)"
        )
        return _save(fig, path)


def metrics_figure(
    entries: Sequence[dict[str, Any]], hands: Sequence[str], mappings: Sequence[str], path: Path
) -> Path:
    """Grouped bars of each metric's value (from the command), hands on x, a bar per mapping, each labelled with
    its value (a 0 is written, a missing value is "n/a")."""
    present = [m for m in METRICS if any(e["metric"] == m for e in entries)]
    cols = 2 if len(present) > 1 else 1
    rows = max(1, -(-len(present) // cols))
    with mpl.rc_context(BASE_FONT):
        fig = _figure(max(6.0 * cols, 1.6 * len(hands) * cols) + 0.5, 3.6 * rows + 0.9)
        axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
        width = 0.8 / len(mappings)
        for ax, metric in zip(axes, present):
            value = {(e["hand"], e["mapping"]): e["value"] for e in entries if e["metric"] == metric}
            top = max([v for v in value.values() if v is not None] or [1.0]) or 1.0
            for j, mapping in enumerate(mappings):
                xs = np.arange(len(hands)) + (j - (len(mappings) - 1) / 2) * width
                ys = [value.get((h, mapping)) for h in hands]
                color = MAPPING_COLORS.get(mapping)
                bars = ax.bar(xs, [0.0 if y is None else y for y in ys], width, color=color, label=mapping)
                labels = ["n/a" if y is None else f"{y:.3g}" for y in ys]
                ax.bar_label(bars, labels, padding=2, fontsize=7, rotation=90 if len(mappings) * len(hands) > 8 else 0)
                for x, y in zip(xs, ys):
                    if y == 0.0:  # a zero bar has no height: a stub in its colour shows whose it is
                        ax.plot([x - width * 0.4, x + width * 0.4], [0, 0], color=color, lw=3, solid_capstyle="butt")
            ax.set_ylim(0, top * 1.25)
            ax.set_xticks(np.arange(len(hands)), hands)
            ax.set_title(METRIC_TITLES.get(metric, metric) + f"\n{metric}")
            ax.set_ylabel(f"error [{METRIC_UNITS.get(UNITS[metric], UNITS[metric])}]")
            ax.grid(axis="y", alpha=0.3)
        for ax in axes[len(present) :]:
            ax.set_axis_off()
        handles, labels = axes[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=len(mappings), frameon=False, title="mapping")
        fig.suptitle("The four metrics per hand and mapping (from the mapper's command; lower is better)")
        return _save(fig, path)


def _draw_object(ax: Any, obj: dict[str, Any] | None) -> list[np.ndarray]:
    """The object's wireframe [mm]; its bounding box corners (for the axes' limits)."""
    if obj is None:
        return []
    c, r = np.array(obj["position"]) * 1e3, obj["radius"] * 1e3
    if obj["shape"] == "sphere":
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
        x, y, z = c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v), c[2] + r * np.cos(v)
        extent = np.full(3, r)
    else:  # a cylinder along the hand frame's x
        length = obj["length"] * 1e3
        a, s = np.meshgrid(np.linspace(0, 2 * np.pi, 12), np.linspace(-0.5, 0.5, 2) * length)
        x, y, z = c[0] + s, c[1] + r * np.cos(a), c[2] + r * np.sin(a)
        extent = np.array([length / 2, r, r])
    ax.plot_wireframe(x, y, z, color=OBJECT_COLOR, lw=0.5, alpha=0.7)
    return [c - extent, c + extent]


def object_label(obj: dict[str, Any]) -> str:
    """`sphere, r = 21.4 mm` (the legend's and the caption's words for a drawn object)."""
    words = f"{obj['shape']}, r = {obj['radius'] * 1e3:.1f} mm"
    if obj["shape"] == "cylinder":
        words += f", {obj['length'] * 1e3:.0f} mm long"
    return words


def drawn_objects(snapshots: Sequence[dict[str, Any]]) -> list[str]:
    """The shapes `hands_figure` draws for these snapshots, in order, each once."""
    return list(dict.fromkeys(s["object"]["shape"] for s in snapshots if s["object"] is not None))


def hands_figure(hand: HandKinematics, mapping: str, snapshots: Sequence[dict[str, Any]], path: Path) -> Path:
    """One mapping's moments of contact and grasp (`snapshots`: {"label", "t", "q_command", "q_sim", "object"}),
    a panel each, all at one scale, in the hand frame [mm]. Solid: the simulated hand; dotted grey: the commanded
    pose (they differ where an object blocks a finger); brown wireframe: the grasp's object, where there is one."""
    n = max(1, len(snapshots))
    with mpl.rc_context(BASE_FONT):
        fig = _figure(3.3 * n + 0.4, 3.7)
        drawn: list[tuple[Any, list[np.ndarray]]] = []
        commanded = False
        for c, snap in enumerate(snapshots):
            ax = fig.add_subplot(1, n, c + 1, projection="3d")
            points: list[np.ndarray] = []
            if snap["q_sim"] is not None:
                commanded = True
                for chain in finger_chains(hand, snap["q_command"]).values():
                    ax.plot(*(chain.T * 1e3), color=COMMAND_COLOR, lw=0.9, ls=":")
            shown = snap["q_sim"] if snap["q_sim"] is not None else snap["q_command"]
            chains = finger_chains(hand, shown)
            for finger, chain in chains.items():
                ax.plot(*(chain.T * 1e3), color=FINGER_COLORS.get(finger, "black"), lw=1.8, marker="o", ms=2)
                points.extend(chain * 1e3)
            ax.plot(*(palm_outline(chains).T * 1e3), color="black", lw=0.9)
            points.extend(_draw_object(ax, snap["object"]))
            ax.set_title(f"{snap['label']}, t = {snap['t']:.2f} s")
            for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
                axis.set_major_locator(MaxNLocator(3))
            ax.tick_params(labelsize=7, pad=1)
            ax.set_xlabel("x [mm]", labelpad=-2)
            ax.set_ylabel("y [mm]", labelpad=-2)
            ax.set_zlabel("z [mm]", labelpad=-2)
            ax.view_init(elev=25, azim=-60)
            drawn.append((ax, points))
        all_points = np.array([p for _, pts in drawn for p in pts])
        if len(all_points):
            lo, hi = all_points.min(axis=0), all_points.max(axis=0)
            centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 20.0)
            for ax, _ in drawn:  # one cube for every panel: equal axes, panels comparable
                ax.set_xlim(centre[0] - half, centre[0] + half)
                ax.set_ylim(centre[1] - half, centre[1] + half)
                ax.set_zlim(centre[2] - half, centre[2] + half)
                ax.set_box_aspect((1, 1, 1), zoom=1.0)
        handles = _finger_handles(hand.fingers)
        handles.append(Line2D([], [], color="black", lw=0.9, label="palm"))
        if commanded:
            handles.append(Line2D([], [], color=COMMAND_COLOR, lw=0.9, ls=":", label="commanded pose"))
        for shape in drawn_objects(snapshots):
            obj = next(s["object"] for s in snapshots if s["object"] is not None and s["object"]["shape"] == shape)
            handles.append(Line2D([], [], color=OBJECT_COLOR, lw=1.5, label=object_label(obj)))
        ncols = len(handles) if n >= 4 else min(4, len(handles))  # a narrow figure: the legend on two rows
        fig.legend(handles=handles, loc="outside lower center", ncols=ncols, frameon=False)
        fig.suptitle(f"{hand.name} · {mapping} mapping: the simulated hand at contact and grasp (hand frame)")
        return _save(fig, path)


def _or_nan(value: float | None) -> float:
    return np.nan if value is None else value


SWEEP_SCALES = {"r_in": (1e3, "mm"), "r_out": (1e3, "mm"), "s": (1.0, "-")}  # results.json's [m] shown in mm
SWEEP_MEANINGS = {
    "r_in": "k = 1 below this thumb–finger distance",
    "r_out": "k = 0 beyond this thumb–finger distance",
    "s": "outer hull scale",
}
SWEEP_ROWS = (
    ("joint_error_cartesian_phase", "joint error while k = 1"),
    ("cartesian_error_joint_phase", "Cartesian error while k = 0"),
)


def sweep_figure(rows: Sequence[dict[str, Any]], defaults: dict[str, float], path: Path) -> Path:
    """The two tip-to-tip metrics (a row each, one scale per row from 0, so that a change reads at its true size)
    against each swept parameter (a column each), every point labelled with its value, the hand's default marked;
    r_in and r_out in mm."""
    parameters = list(dict.fromkeys(r["parameter"] for r in rows))
    cols = max(1, len(parameters))
    with mpl.rc_context(BASE_FONT):
        fig = _figure(max(11.0, 3.7 * cols + 0.6), 5.6)
        axes = fig.subplots(len(SWEEP_ROWS), cols, squeeze=False, sharey="row")
        mappings: list[str] = []
        hands: list[str] = []
        for c, parameter in enumerate(parameters):
            points = sorted((r for r in rows if r["parameter"] == parameter), key=lambda r: r["value"])
            scale, unit = SWEEP_SCALES.get(parameter, (1.0, "-"))
            xs = [r["value"] * scale for r in points]
            mapping = points[0]["mapping"]
            mappings += [mapping] if mapping not in mappings else []
            hands += [points[0]["hand"]] if points[0]["hand"] not in hands else []
            color = MAPPING_COLORS.get(mapping, "black")
            for r, (metric, title) in enumerate(SWEEP_ROWS):
                ax = axes[r][c]
                ys = [_or_nan(p[metric]) for p in points]
                ax.plot(xs, ys, "o-", color=color, ms=4)
                for x, y in zip(xs, ys):
                    label, at = ("n/a", 0.0) if np.isnan(y) else (f"{y:#.3g}", y)
                    ax.annotate(label, (x, at), textcoords="offset points", xytext=(0, 5), ha="center", fontsize=7)
                if parameter in defaults:
                    ax.axvline(defaults[parameter] * scale, color="grey", ls=":", lw=1)
                ax.set_xticks(xs, [f"{x:g}" for x in xs])
                ax.grid(alpha=0.3)
                if c == 0:
                    ax.set_ylabel(f"{title}\n[{METRIC_UNITS.get(UNITS[metric], UNITS[metric])}]")
                if r == 0:
                    ax.set_title(f"{parameter} ({mapping} mapping)")
                else:
                    meaning = SWEEP_MEANINGS.get(parameter)
                    ax.set_xlabel(f"{parameter} [{unit}]" + (f": {meaning}" if meaning else ""))
        for r, (metric, _) in enumerate(SWEEP_ROWS):
            top = np.nanmax([_or_nan(p[metric]) for p in rows] + [0.0]) or 1.0
            axes[r][0].set_ylim(0, top * 1.3)  # from 0, room for the labels
        handles = [
            Line2D([], [], color=MAPPING_COLORS.get(m, "black"), marker="o", ms=4, label=f"{m} mapping")
            for m in mappings
        ]
        handles.append(Line2D([], [], color="grey", ls=":", label="the hand's default"))
        fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), frameon=False)
        fig.suptitle(
            f"{', '.join(hands)} · tip-to-tip: the two metrics against each transition parameter\n"
            "(one changed at a time, the others at the hand's default; lower is better)"
        )
        return _save(fig, path)
