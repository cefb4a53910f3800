"""The report's figures as PNG files (matplotlib, Agg canvas; no pyplot, so no global state or display needed).

- gains: k of every non-thumb finger over the tip-to-tip motion, a panel per hand and mapping (the paper's Fig. 4);
- metrics: the four metrics as grouped bars, hands × mappings (Fig. 6);
- hands_<hand>_<mapping>: line drawings of the TH link chains at the contact and grasp moments (Fig. 5);
- sweep: the two tip-to-tip metrics against r_in, r_out and s on one hand.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from shared.evaluation.chains import finger_chains, palm_outline
from shared.evaluation.metrics import METRICS, UNITS
from shared.hands import HandKinematics

FINGER_COLORS = {"thumb": "#9467bd", "index": "#1f77b4", "middle": "#ff7f0e", "ring": "#2ca02c", "little": "#d62728"}
MAPPING_COLORS = {"distance": "#1f77b4", "workspace": "#2ca02c", "joint": "#9467bd", "cartesian": "#ff7f0e"}
DPI = 90


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI, format="png")
    return path


def gains_figure(
    series: dict[tuple[str, str], dict[str, Any]], hands: Sequence[str], mappings: Sequence[str], path: Path
) -> Path:
    """`series[(hand, mapping)]`: {"fingers", "t" (N,), "k" (N, F), "k_reference" (N, F)}."""
    rows, cols = len(hands), len(mappings)
    fig = Figure(figsize=(3.6 * cols, 1.9 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True)
    for r, hand in enumerate(hands):
        for c, mapping in enumerate(mappings):
            ax = axes[r][c]
            s = series.get((hand, mapping))
            if s is None:
                ax.set_axis_off()
                continue
            baseline = mapping not in ("distance", "workspace")
            for j, finger in enumerate(s["fingers"]):
                if finger == "thumb":
                    continue
                color = FINGER_COLORS.get(finger, "black")
                ax.plot(s["t"], s["k"][:, j], color=color, lw=1.3, label=f"k {finger}")
                if baseline:
                    ax.plot(s["t"], s["k_reference"][:, j], color=color, lw=0.8, ls="--", alpha=0.6)
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
            title = f"{hand} · {mapping}" + (" (dashed: distance-based k, its windows)" if baseline else "")
            ax.set_title(title, fontsize=8)
            if c == 0:
                ax.set_ylabel("k [-]")
            if r == rows - 1:
                ax.set_xlabel("t [s]")
        handles, labels = axes[r][0].get_legend_handles_labels()
        if handles:
            axes[r][-1].legend(handles, labels, fontsize=7, loc="upper right")
    fig.suptitle("Transition gains over the tip-to-tip motion (thumb meets index, middle, ring, little in turn)")
    return _save(fig, path)


def metrics_figure(
    entries: Sequence[dict[str, Any]], hands: Sequence[str], mappings: Sequence[str], path: Path
) -> Path:
    """Grouped bars of each metric's value (from the command), hands on x, a bar per mapping."""
    present = [m for m in METRICS if any(e["metric"] == m for e in entries)]
    cols = 2 if len(present) > 1 else 1
    rows = max(1, -(-len(present) // cols))
    fig = Figure(figsize=(6.0 * cols, 3.4 * rows), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    width = 0.8 / len(mappings)
    for ax, metric in zip(axes, present):
        value = {(e["hand"], e["mapping"]): e["value"] for e in entries if e["metric"] == metric}
        for j, mapping in enumerate(mappings):
            xs = np.arange(len(hands)) + (j - (len(mappings) - 1) / 2) * width
            ys = [value.get((h, mapping)) for h in hands]
            ax.bar(xs, [0.0 if y is None else y for y in ys], width, label=mapping, color=MAPPING_COLORS.get(mapping))
            for x, y in zip(xs, ys):
                if y is None:
                    ax.text(x, 0, "n/a", ha="center", va="bottom", fontsize=6, rotation=90)
        ax.set_xticks(np.arange(len(hands)), hands, fontsize=8)
        ax.set_title(metric, fontsize=9)
        ax.set_ylabel(f"[{UNITS[metric]}]")
        ax.grid(axis="y", alpha=0.3)
    for ax in axes[len(present) :]:
        ax.set_axis_off()
    axes[0].legend(fontsize=7)
    fig.suptitle("Figure 6 metrics (from the mapper's command)")
    return _save(fig, path)


def _draw_object(ax: Any, obj: dict[str, Any] | None) -> list[np.ndarray]:
    if obj is None:
        return []
    c, r = np.array(obj["position"]), obj["radius"]
    if obj["shape"] == "sphere":
        u, v = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(0, np.pi, 9))
        x, y, z = c[0] + r * np.cos(u) * np.sin(v), c[1] + r * np.sin(u) * np.sin(v), c[2] + r * np.cos(v)
    else:  # a cylinder along the hand frame's x
        a, s = np.meshgrid(np.linspace(0, 2 * np.pi, 12), np.linspace(-0.5, 0.5, 2) * obj["length"])
        x, y, z = c[0] + s, c[1] + r * np.cos(a), c[2] + r * np.sin(a)
    ax.plot_wireframe(x, y, z, color="#8c564b", lw=0.4, alpha=0.7)
    extent = np.full(3, r) if obj["shape"] == "sphere" else np.array([obj["length"] / 2, r, r])
    return [c - extent, c + extent]


def hands_figure(hand: HandKinematics, mapping: str, snapshots: Sequence[dict[str, Any]], path: Path) -> Path:
    """One mapping's moments of contact and grasp (`snapshots`: {"label", "t", "q_command", "q_sim", "object"}),
    a panel each, all at one scale. Solid: the simulated hand; dotted grey: the commanded pose (they differ where
    an object blocks a finger)."""
    fig = Figure(figsize=(2.5 * max(1, len(snapshots)), 2.9))
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.04, top=0.8, wspace=0.05)
    drawn: list[tuple[Any, list[np.ndarray]]] = []
    for c, snap in enumerate(snapshots):
        ax = fig.add_subplot(1, len(snapshots), c + 1, projection="3d")
        points: list[np.ndarray] = []
        if snap["q_sim"] is not None:
            for chain in finger_chains(hand, snap["q_command"]).values():
                ax.plot(*chain.T, color="#aaaaaa", lw=0.8, ls=":")
        shown = snap["q_sim"] if snap["q_sim"] is not None else snap["q_command"]
        chains = finger_chains(hand, shown)
        for finger, chain in chains.items():
            ax.plot(*chain.T, color=FINGER_COLORS.get(finger, "black"), lw=1.6, marker="o", ms=1.5)
            points.extend(chain)
        ax.plot(*palm_outline(chains).T, color="black", lw=0.8)
        points.extend(_draw_object(ax, snap["object"]))
        ax.set_title(f"{snap['label']}\nt = {snap['t']:.2f} s", fontsize=7)
        ax.tick_params(labelsize=5, pad=0)
        ax.view_init(elev=25, azim=-60)
        drawn.append((ax, points))
    all_points = np.array([p for _, pts in drawn for p in pts])
    if len(all_points):
        lo, hi = all_points.min(axis=0), all_points.max(axis=0)
        centre, half = (lo + hi) / 2, max(float((hi - lo).max()) / 2, 0.02)
        for ax, _ in drawn:  # one cube for every panel: equal axes, panels comparable
            ax.set_xlim(centre[0] - half, centre[0] + half)
            ax.set_ylim(centre[1] - half, centre[1] + half)
            ax.set_zlim(centre[2] - half, centre[2] + half)
            ax.set_box_aspect((1, 1, 1))
    fig.suptitle(f"{hand.name} · {mapping}: at contact and grasp (hand frame [m]; brown: the object)", fontsize=9)
    return _save(fig, path)


def _or_nan(value: float | None) -> float:
    return np.nan if value is None else value


def sweep_figure(rows: Sequence[dict[str, Any]], defaults: dict[str, float], path: Path) -> Path:
    """The two tip-to-tip metrics against each swept parameter (left axis: joint error, right: Cartesian)."""
    parameters = list(dict.fromkeys(r["parameter"] for r in rows))
    fig = Figure(figsize=(4.2 * max(1, len(parameters)), 3.2), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, max(1, len(parameters)), squeeze=False)).ravel()
    for ax, parameter in zip(axes, parameters):
        points = sorted((r for r in rows if r["parameter"] == parameter), key=lambda r: r["value"])
        xs = [r["value"] for r in points]
        joint = [_or_nan(r["joint_error_cartesian_phase"]) for r in points]
        cart = [_or_nan(r["cartesian_error_joint_phase"]) for r in points]
        ax.plot(xs, joint, "o-", color="#1f77b4", label="joint error, k = 1 [rad]")
        ax.set_xlabel(f"{parameter} ({points[0]['mapping']} mapping)" if points else parameter)
        ax.set_ylabel("joint_error_cartesian_phase [rad]", color="#1f77b4", fontsize=8)
        twin = ax.twinx()
        twin.plot(xs, cart, "s--", color="#ff7f0e", label="Cartesian error, k = 0 [-]")
        twin.set_ylabel("cartesian_error_joint_phase [-]", color="#ff7f0e", fontsize=8)
        if parameter in defaults:
            ax.axvline(defaults[parameter], color="grey", ls=":", lw=1)
        ax.grid(alpha=0.3)
        ax.set_title(f"{points[0]['hand']} · tip-to-tip · {parameter}" if points else parameter, fontsize=9)
    fig.suptitle("Sensitivity of the tip-to-tip metrics to the transition parameters (dotted: default)")
    return _save(fig, path)
