"""report.md: the results as tables, the figures, and the exact definitions behind every number."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from shared.apps.evaluation import plots
from shared.apps.evaluation.metrics import METRICS, PHASE_METRICS, UNITS
from shared.models.hands import load_hand

DEFINITIONS = """\
All errors use `shared.algorithms.figures.quality` (the live metrics logger's definitions), per TH finger other than
the thumb:

- **joint error** of finger f [rad]: ‖q_TH,f − JointMap(q_PH)_f‖₂ over the finger's actuated joints — how far the
  finger's shape departs from the joint map.
- **Cartesian error** of finger f [-]: ‖(p_TH,f − p_TH,thumb) − c_s (p_PH,f − p_PH,thumb)‖₂ / d_open, the TH
  thumb→fingertip vector against the PH's scaled by c_s (TH thumb length / PH thumb length), normalized by the TH's
  thumb–index tip distance in the open hand (the joint-mapped open PH pose), so hands of different size compare.

The four metrics (Figure 6 of the paper):

- `joint_error_cartesian_phase` [rad], tip_to_tip: per finger, the mean joint error over the frames where the
  finger's gain k = 1 exactly (the Cartesian mapping enforced).
- `cartesian_error_joint_phase` [-], tip_to_tip: per finger, the mean Cartesian error over the frames where k = 0
  exactly (the joint mapping enforced).
- `sphere_cartesian_error` [-], sphere: per finger (every non-thumb finger), the Cartesian error at the grasp.
- `cylinder_joint_error` [rad], cylinder: the index's joint error at the grasp (the finger that pinches; the other
  fingers take no part in the grasp).

- A metric's `value` is the mean of its per-finger values (each finger counts once, however many frames its
  window has); a finger whose window is empty is `null` and left out of the mean, with a `note`.
- **Windows.** The hybrids (distance, workspace) use their own gains. The baselines have no gain of their own
  (joint: k ≡ 0, cartesian: k ≡ 1), so they are measured on the frames where the **distance-based** gain of the
  same PH frame (a distance-mode mapper with the hand's default r_in, r_out) is 1 or 0: the same frames for both
  baselines, and the distance hybrid's frames.
- **Command and simulation.** `value` is computed from the mapper's command (what the mapping asks for; the joint
  baseline's joint error is 0 by construction); `value_sim` from the simulator's joint positions after the frame's
  physics steps (what the simulated robot reached: tracking lag, and where an object blocks a finger, the
  object's push).
- **The grasp** is the last frame: for the sphere, the closed PH held `settle` seconds after its 4 s closing (so
  that the simulated fingers come to rest); for the cylinder, the end of the 0.5 s hold of the thumb–index pinch.
  A PH finger stops (holds the joint values of the frame whose command made the contact) when its TH finger,
  any link of it, touches the object in the simulator — the services' own rule (shared/nodes/grasp.py): in the
  sphere each finger on its own touch; in the cylinder the thumb and the index together, once both touch (a thumb
  resting on the rod first keeps pressing while the index closes). `grasped`: the thumb and every finger the
  grasp needs (sphere: all the TH's fingers; cylinder: the index) touch the object at the last frame. The grasp
  metrics are given only where the grasp happened: elsewhere they are null, with the reason in the note (a metric
  "at the grasp" of a grasp that did not happen would measure nothing).
- **Sphere: the joint mapping enforced.** As in the paper ("only the joint mapping is enforced here, so both
  mappings coincide"), the hybrids run the sphere with k ≡ 0: the joint mapping. No PH motion could give that
  through the distance-based gains, whose thumb gain is 1 throughout (eq. 17). So distance, workspace and joint
  command the same joints frame by frame and give the same figures (`enforced_mapping`: joint); the Cartesian
  baseline keeps k ≡ 1. The suite therefore runs the sphere once per hand (the joint mapping's run, or the first
  hybrid's without it) and reports it for all three (`runs`: `run_by`); tests/test_eval_grasps.py runs all three
  and asserts they are identical.
- **Objects.** The sphere is the scenario's (`scenarios.sphere_for`, the same for every mapping of a TH), chosen
  from the hand's geometry, not from any result: the PH closing mapped through the joint map gives the TH's open
  and closed poses; for a centre c, each finger's distance from c to its nearest link surface (PyBullet collision
  shapes) in the open and the closed pose; the radius halfway between the farthest closed finger and the nearest
  open one, so that every finger, the thumb included, starts clear of the sphere and ends pressing into it; the
  centre maximizes that margin; the radius at most 0.3 × the TH's open thumb–index tip distance (a hand-sized
  object). The cylinder (radius 4 mm) is placed for each TH *and mapping* where that mapping puts the TH thumb
  and index tips when the PH tips meet (a mapper-only run of the pinch to the contact; the midpoint of the two
  tips: `scenarios.rod_for`, which the service simulator uses too, for the graph's mapping). Its axis is the hand
  frame's x (the knuckle row), across the thumb–index line. `contact_gain`: the index's gain k when each finger
  first touched (1: in the Cartesian phase; 0: still on the joint map). Under a joint map the TH index goes where the
  PH index's joints take it, so the PH pinch decides whether it crosses the tips' meeting point before its gain
  reaches 1: with the tip-to-tip pinch (the index's MCP flexed 0.54 rad) dlr_hit2's index did, with both hybrids, and
  allegro's with the workspace mapping. The cylinder's PH motion is therefore a rod pinch of its own (below), with
  which every hybrid run's index first touches the rod at k ≥ 0.99.
- **Motions.** tip_to_tip: the PH thumb meets index, middle, ring and little in turn (1.5 s in, 0.5 s held, 1.5 s
  out each); every TH gets the whole PH motion, its fingers following the PH fingers that drive them (3-fingered:
  index, middle; Allegro: index, middle, ring). sphere: every PH flexion joint closes uniformly over 4 s. cylinder:
  the rod pinch (`motions.rod_pinch`, the glove emulator's cylinder scenario too), 1.5 s in and 0.5 s held: its
  contact has the PH index's MCP extended and its PIP and DIP at their limits, the thumb (and the index's
  abduction) solved so that the tips meet; on the way in the index closes from its tip (DIP over the first 60 %
  of the approach, PIP from 20 to 80 %, MCP from 40 % on), the thumb over the whole approach. A pad-to-pad pinch
  with the index nearly extended is out of this PH's reach: its thumb (50 mm from the CMC) meets the 82 mm
  index's tip only with 2.5 rad of index flexion or more.
- **Tip contact** (a diagnostic): while the PH thumb and finger tips touch (closer than `ph_touch_m`), how far apart
  the TH thumb and finger tips are [mm].
- **Lock-step.** Each PH frame is mapped, the command applied and the simulator stepped `steps_per_frame` times
  before the next frame; the simulator's contacts are read after the steps. No clock, no transport: a run is
  deterministic and as fast as the CPU allows. The sensitivity sweep maps tip-to-tip without the simulator (no
  object there, so the simulator cannot change the metrics, which come from the command).
"""


def fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "–"
    if isinstance(value, float):
        return f"{value:.{digits}g}"
    return str(value)


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    """A markdown table and the blank line after it."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return [*lines, ""]


def summary_rows(results: dict[str, Any], key: str = "value") -> list[list[Any]]:
    """hand, mapping, then each metric's value: the main results table."""
    index = {(e["hand"], e["mapping"], e["metric"]): e for e in results["results"]}
    metrics = [m for m in METRICS if any(e["metric"] == m for e in results["results"])]
    rows = []
    for hand in results["hands"]:
        for mapping in results["mappings"]:
            rows.append([hand, mapping, *[index.get((hand, mapping, m), {}).get(key) for m in metrics]])
    return rows


def summary_header(results: dict[str, Any]) -> list[str]:
    metrics = [m for m in METRICS if any(e["metric"] == m for e in results["results"])]
    return ["hand", "mapping", *[f"{m} [{UNITS[m]}]" for m in metrics]]


COINCIDE_WHY = {
    "tip_to_tip": "each mapping its own gains (the baselines k ≡ 0 and k ≡ 1): none is expected to coincide",
    "sphere": "distance and workspace enforce the joint mapping there (k ≡ 0, the paper's protocol), so they "
    "command what joint commands, frame by frame; the Cartesian baseline keeps k ≡ 1",
    "cylinder": "each mapping its own pinch, the rod placed where that mapping's tips meet: none is expected to "
    "coincide",
}


def coinciding(results: dict[str, Any], experiment: str) -> list[list[Any]]:
    """Per hand, the groups of mappings whose entries of `experiment` hold the same figures (value, per finger,
    value_sim): [hand, "a = b = c", ...]."""
    rows = []
    for hand in results["hands"]:
        entries = [e for e in results["results"] if e["hand"] == hand and e["experiment"] == experiment]
        groups: dict[str, list[str]] = {}
        without = []
        for mapping in results["mappings"]:
            own = [e for e in entries if e["mapping"] == mapping]
            if not own:
                continue
            if all(e["value"] is None for e in own):  # nothing to compare (no grasp): not "the same figures"
                without.append(mapping)
                continue
            key = repr([(e["metric"], e["value"], e["per_finger"], e["value_sim"]) for e in own])
            groups.setdefault(key, []).append(mapping)
        same = [" = ".join(g) for g in groups.values() if len(g) > 1]
        rows.append([hand, "; ".join(same) or "none", ", ".join(without) or "–"])
    return rows


def success_rows(results: dict[str, Any]) -> list[list[Any]]:
    table = results.get("grasp_success") or {}
    rows = []
    for experiment, per_mapping in table.items():
        cells = [per_mapping.get(m) for m in results["mappings"]]
        total = [sum(c[k] for c in cells if c) for k in ("grasped", "runs")]
        rows.append(
            [experiment, *[f"{c['grasped']}/{c['runs']}" if c else "–" for c in cells], f"{total[0]}/{total[1]}"]
        )
    return rows


def write_figures(results: dict[str, Any], raw: dict[str, Any], out: Path) -> dict[str, Path]:
    hands, mappings = results["hands"], results["mappings"]
    figures: dict[str, Path] = {}
    series = {(r["hand"], r["mapping"]): r["series"] for r in raw["main"] if r["series"]}
    if series:
        figures["gains"] = plots.gains_figure(series, hands, mappings, out / "gains.png")
    figures["metrics"] = plots.metrics_figure(results["results"], hands, mappings, out / "metrics.png")
    for hand in hands:  # drawn by the jobs (in the workers); any a job did not draw is drawn here
        for mapping in mappings:
            result = next((r for r in raw["main"] if (r["hand"], r["mapping"]) == (hand, mapping)), None)
            if result is None or not result["snapshots"]:
                continue
            path = Path(result["figure"]) if result.get("figure") else None
            if path is None or not path.is_file():
                path = plots.hands_figure(
                    load_hand(hand), mapping, result["snapshots"], out / f"hands_{hand}_{mapping}.png"
                )
            figures[f"hands_{hand}_{mapping}"] = path
    sweep = results.get("sweep")
    if sweep and sweep["points"]:
        hand_params = results["parameters"]["mapping"].get(sweep["hand"], {})
        defaults: dict[str, float] = next(iter(hand_params.values()), {}) if hand_params else {}
        figures["sweep"] = plots.sweep_figure(sweep["points"], defaults, out / "sweep.png")
    return figures


def hand_figure_objects(raw: dict[str, Any]) -> list[str]:
    """The shapes of the objects drawn in the hand figures (from `raw`'s snapshots), each once."""
    return plots.drawn_objects([s for r in raw["main"] for s in r["snapshots"]])


def hands_caption(objects: Sequence[str]) -> str:
    """The hand figures' caption, naming only the objects they draw (`objects`: their shapes)."""
    words = "Solid: the simulated hand (a colour per finger, black: the palm); dotted grey: the commanded pose"
    if objects:
        words += "; brown wireframe: the grasp's object (" + ", ".join(objects) + ")"
    return words + ". Axes in mm, in the hand frame; every panel of a figure at one scale."


def _header_section(results: dict[str, Any]) -> list[str]:
    """The title, what ran, and the wall time."""
    ev = results["parameters"]["evaluation"]
    t = results["timing"]
    return [
        "# handmap evaluation: the seed paper's Section 3 protocol",
        "",
        f"Hands: {', '.join(results['hands'])}. Mappings: {', '.join(results['mappings'])}. "
        f"Experiments: {', '.join(results['experiments'])}. Primary hand: {ev['primary']}.",
        "",
        f"Lock-step at {ev['frame_rate']:g} PH frames per second of motion time, {ev['steps_per_frame']} physics "
        f"steps of {1e3 / ev['physics_rate']:g} ms per frame. Wall time {t.get('total_s', t['wall_s']):.1f} s "
        f"(the runs {t['wall_s']:.1f} s on {t['jobs']} process(es), workspace precompute included where the cache "
        "was cold; the rest, figures and files).",
        "",
    ]


def _results_section(results: dict[str, Any], figures: dict[str, Path]) -> list[str]:
    """The main tables (command and simulated joints), the metrics and gains figures."""
    lines = [
        "## Results (from the mapper's command)",
        "",
        *_table(summary_header(results), summary_rows(results)),
        "## Results (from the simulated joints)",
        "",
        *_table(summary_header(results), summary_rows(results, "value_sim")),
    ]
    if "metrics" in figures:
        lines += ["![the four metrics](metrics.png)", ""]
    if "gains" in figures:
        lines += ["## Transition gains (tip-to-tip)", "", "![gains over time](gains.png)", ""]
    return lines


def _per_finger_section(results: dict[str, Any]) -> list[str]:
    """Each metric's per-finger values, window sizes and notes."""
    lines = ["## Per finger", ""]
    for metric in METRICS:
        entries = [e for e in results["results"] if e["metric"] == metric]
        if not entries:
            continue
        fingers = list(dict.fromkeys(f for e in entries for f in e["per_finger"]))
        rows = [
            [
                e["hand"],
                e["mapping"],
                *[e["per_finger"].get(f) for f in fingers],
                ", ".join(f"{f} {n}" for f, n in e["frames"].items()) if metric.endswith("phase") else "",
                e.get("note", ""),
            ]
            for e in entries
        ]
        lines += [f"### {metric} [{UNITS[metric]}]", ""]
        lines += _table(["hand", "mapping", *fingers, "frames per finger", "note"], rows)
    return lines


def _coincide_section(results: dict[str, Any]) -> list[str]:
    lines = ["## Which mappings coincide, and why", ""]
    for experiment in results["experiments"]:
        lines += [f"**{experiment}**: {COINCIDE_WHY.get(experiment, '')}.", ""]
        lines += _table(
            ["hand", "mappings with the same figures", "no figures (no grasp)"], coinciding(results, experiment)
        )
    return lines


def _grasps_section(results: dict[str, Any]) -> list[str]:
    """Grasp success over the runs, and per run which TH fingers touched, when, at which index gain."""
    grasps = [e for e in results["results"] if "grasped" in e]
    if not grasps:
        return []
    lines = ["## Grasp success (runs grasped / runs, over the hands)", ""]
    lines += _table(["experiment", *results["mappings"], "all"], success_rows(results))
    lines += ["## Grasps: which TH fingers touched the object, and when", ""]
    rows = [
        [
            e["experiment"],
            e["hand"],
            e["mapping"] + (f" (runs {e['enforced_mapping']})" if e.get("enforced_mapping") else ""),
            ", ".join(f"{f} {t:.2f} s (k {e['contact_gain'].get(f, 0.0):.2f})" for f, t in e["contact_time_s"].items())
            or "none",
            ", ".join(e["touching"]) or "none",
            "yes" if e["grasped"] else "no",
        ]
        for e in grasps
    ]
    header = ["experiment", "hand", "mapping", "first contact (index k then)", "touching at the grasp", "grasped"]
    return lines + _table(header, rows)


def _tip_contact_section(results: dict[str, Any]) -> list[str]:
    if not results["tip_contacts"]:
        return []
    lines = ["## Tip contact (tip-to-tip): TH thumb–finger tip distance while the PH tips touch [mm]", ""]
    keys = (
        "hand",
        "mapping",
        "finger",
        "frames",
        "gap_command_mm_min",
        "gap_command_mm_mean",
        "gap_command_mm_max",
        "gap_sim_mm_mean",
        "gap_sim_mm_max",
    )
    rows = [[c[k] for k in keys] for c in results["tip_contacts"]]
    header = [
        "hand",
        "mapping",
        "finger",
        "frames",
        "command min",
        "command mean",
        "command max",
        "sim mean",
        "sim max",
    ]
    return lines + _table(header, rows)


def _mm(value: float | None) -> str:
    return "-" if value is None else f"{value:.2f}"


def _collision_section(results: dict[str, Any]) -> list[str]:
    rows = results.get("collision_effect")
    if not rows:
        return []
    lines = [
        "## The collision step's effect (tip-to-tip, the same run with `collision_avoidance` off)",
        "",
        "Each hand and mapping's tip-to-tip run again without the collision step: the two tip-to-tip metrics from the "
        "command (and the simulated joints), with the step and without it; the share of frames whose command differs "
        "and the largest joint difference; the smallest commanded thumb–finger tip gap while the PH tips touch [mm].",
        "",
    ]
    by_pair: dict[tuple[str, str], dict[str, dict]] = {}
    for r in rows:
        by_pair.setdefault((r["hand"], r["mapping"]), {})[r["metric"]] = r
    header = ["hand", "mapping"]
    for metric in PHASE_METRICS:
        header += [f"{metric} with", "without", "sim with", "sim without"]
    header += ["commands changed [%]", "largest change [rad]", "tip gap min with / without [mm]"]
    table = []
    for (hand, mapping), metrics in by_pair.items():
        row: list[Any] = [hand, mapping]
        for metric in PHASE_METRICS:
            m = metrics[metric]
            row += [m["with_step"], m["without_step"], m["with_step_sim"], m["without_step_sim"]]
        gaps = metrics["tip_gap_command_mm_min"]
        pinch = ", ".join(f"{f} {_mm(v)} / {_mm(gaps['without_step'].get(f))}" for f, v in gaps["with_step"].items())
        row += [gaps["commands_changed_percent"], gaps["largest_change_rad"], pinch]
        table.append(row)
    return lines + _table(header, table)


def _hands_section(results: dict[str, Any], figures: dict[str, Path], drawn: Sequence[str]) -> list[str]:
    hand_figures = [k for k in figures if k.startswith("hands_")]
    if not hand_figures:
        return []
    lines = ["## The hands at contact and grasp", "", hands_caption(drawn), ""]
    for hand in results["hands"]:
        shown = [k for k in hand_figures if k.startswith(f"hands_{hand}_")]
        if shown:
            lines += [f"### {hand}", ""] + [f"![{k[6:]}]({figures[k].name})" for k in shown] + [""]
    return lines


def _sweep_section(results: dict[str, Any], figures: dict[str, Path]) -> list[str]:
    sweep = results.get("sweep")
    if not (sweep and sweep["points"]):
        return []
    lines = [
        f"## Sensitivity ({sweep['hand']}, tip-to-tip, mapper only)",
        "",
        "Each parameter varied alone, the others at the hand's defaults.",
        "",
    ]
    keys = ("parameter", "value", "mapping", "joint_error_cartesian_phase", "cartesian_error_joint_phase")
    rows = [[p[k] for k in keys] for p in sweep["points"]]
    header = ["parameter", "value", "mapping", *(f"{m} [{UNITS[m]}]" for m in PHASE_METRICS)]
    lines += _table(header, rows)
    if "sweep" in figures:
        lines += ["![sensitivity sweep](sweep.png)", ""]
    return lines


def _definitions_section(results: dict[str, Any]) -> list[str]:
    """The definitions, every run's mapping parameters, the evaluation settings and the software."""
    ev = results["parameters"]["evaluation"]
    lines = ["## Definitions", "", DEFINITIONS, "## Parameters", ""]
    params = results["parameters"]["mapping"]
    names = list(dict.fromkeys(k for per_hand in params.values() for p in per_hand.values() for k in p))
    rows = [
        [hand, mapping, *[p.get(n) for n in names if n != "mode"]]
        for hand, per_hand in params.items()
        for mapping, p in per_hand.items()
    ]
    lines += _table(["hand", "mapping", *[n for n in names if n != "mode"]], rows)
    lines += ["Evaluation: " + ", ".join(f"{k} = {v}" for k, v in ev.items() if k != "sweep_values"), ""]
    lines += ["## Software", "", *[f"- {k}: {v}" for k, v in results["software"].items()], ""]
    return lines


def write_report(results: dict[str, Any], figures: dict[str, Path], out: Path, drawn: Sequence[str] = ()) -> Path:
    """report.md, section by section. `drawn`: the shapes of the objects the hand figures draw
    (`hand_figure_objects`)."""
    lines = [
        *_header_section(results),
        *_results_section(results, figures),
        *_per_finger_section(results),
        *_coincide_section(results),
        *_grasps_section(results),
        *_tip_contact_section(results),
        *_collision_section(results),
        *_hands_section(results, figures, drawn),
        *_sweep_section(results, figures),
        *_definitions_section(results),
    ]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
