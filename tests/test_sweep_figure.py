"""`handmap eval`'s sweep.png (shared/apps/evaluation/plots.py), in process: a figure of the size of the others, from
sweep points as results.json holds them, a missing value included."""

from __future__ import annotations

from pathlib import Path

from shared.apps.evaluation.plots import DPI, sweep_figure

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
VALUES = {"r_in": ("distance", (0.005, 0.01, 0.015, 0.025)), "r_out": ("distance", (0.03, 0.045, 0.06, 0.08))}
VALUES["s"] = ("workspace", (1.2, 1.5, 2.0, 3.0))


def _points() -> list[dict]:
    points = []
    for parameter, (mapping, values) in VALUES.items():
        for i, value in enumerate(values):
            points.append(
                {
                    "hand": "allegro",
                    "mapping": mapping,
                    "parameter": parameter,
                    "value": value,
                    "joint_error_cartesian_phase": 1.6 + 0.01 * i,
                    "cartesian_error_joint_phase": None if (parameter, i) == ("s", 3) else 0.57 + 0.02 * i,
                }
            )
    return points


def test_sweep_png_is_a_figure_of_the_others_size(tmp_path: Path) -> None:
    from matplotlib.image import imread

    path = sweep_figure(_points(), {"r_in": 0.015, "r_out": 0.045, "s": 1.5}, tmp_path / "sweep.png")
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    height, width = imread(path).shape[:2]
    assert 1650 <= width <= 3000 and height >= 500 and DPI >= 150, f"{width}×{height} px"
