"""The whole evaluation: every (hand, mapping) through the selected experiments, the sensitivity sweep, in parallel.

Work is cut into independent runs (one per hand and mapping, one per sweep point), each a deterministic function of
its arguments, so the results do not depend on how the runs are spread over processes. Worker processes are
spawned, not forked: a clean interpreter per worker whatever the parent imported. Each run loads its own hands,
mapper and simulator; the workspace data comes from the cache or is built there (cold cache: the first run of a
hand pair builds it).
"""

from __future__ import annotations

import multiprocessing
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from shared.algorithms.figures.quality import Quality
from shared.algorithms.mapping import MODES, resolve_parameters
from shared.apps import compiled
from shared.apps.evaluation.metrics import PHASE_METRICS, tip_contacts, trace_metrics
from shared.apps.evaluation.runner import EXPERIMENTS, HYBRIDS, RunSettings, make_mapper, run
from shared.core.errors import HandmapError
from shared.models.hands import load_hand

HANDS = ("three_finger", "allegro", "dlr_hit2", "ubhand4")
MAPPINGS = ("distance", "workspace", "joint", "cartesian")
SWEEP_HAND = "allegro"
# Parameter -> (mapping it acts in, values). The other parameters keep the hand's defaults.
SWEEP: dict[str, tuple[str, tuple[float, ...]]] = {
    "r_in": ("distance", (0.005, 0.01, 0.015, 0.025)),
    "r_out": ("distance", (0.03, 0.045, 0.06, 0.08)),
    "s": ("workspace", (1.2, 1.5, 2.0, 3.0)),
}


@dataclass(frozen=True)
class EvalConfig:
    hands: Sequence[str] = HANDS  # (the CLI gives a list)
    mappings: tuple[str, ...] = MAPPINGS
    experiments: tuple[str, ...] = EXPERIMENTS
    settings: RunSettings = field(default_factory=RunSettings)
    sweep: bool = True
    sweep_hand: str = SWEEP_HAND
    sweep_values: dict[str, tuple[str, tuple[float, ...]]] = field(default_factory=lambda: dict(SWEEP))
    jobs: int = 2
    collision_compare: bool = True  # tip-to-tip once more per hand and mapping with the collision step off


def check_config(config: EvalConfig) -> None:
    """Bad names are errors before any work starts."""
    for name, given, known in (("mapping", config.mappings, MODES), ("experiment", config.experiments, EXPERIMENTS)):
        for value in given:
            if value not in known:
                raise HandmapError(f"unknown {name} {value!r}: expected one of {', '.join(known)}")
        if not given:
            raise HandmapError(f"no {name} selected")
    if not config.hands:
        raise HandmapError("no hand selected")
    for hand in {*config.hands, *([config.sweep_hand] if config.sweep else [])}:
        if load_hand(hand).config.role != "target":
            raise HandmapError(f"hand {hand!r} is not a target hand (role = {load_hand(hand).config.role!r})")
    if config.jobs < 1:
        raise HandmapError(f"jobs must be at least 1, got {config.jobs}")
    for parameter, (mapping, _) in config.sweep_values.items():
        if mapping not in MODES:
            raise HandmapError(f"sweep of {parameter}: unknown mapping {mapping!r}")


# --- the runs (executed in worker processes) ------------------------------------------------------------------


@dataclass(frozen=True)
class Job:
    kind: str  # "main" | "sweep"
    hand: str
    mapping: str
    experiments: tuple[str, ...]
    settings: RunSettings
    overrides: tuple[tuple[str, float], ...] = ()  # sweep: the parameter changed
    figures: str | None = None  # folder for this job's figure of the hand at contact and grasp
    # Experiments another job of the same hand runs for this one: (experiment, that job's mapping). The hybrids'
    # sphere enforces the joint mapping, so it is one run per hand (`share_sphere`).
    borrows: tuple[tuple[str, str], ...] = ()
    collision_compare: bool = False  # the tip-to-tip run again with collision_avoidance off, beside the normal one

    @property
    def label(self) -> str:
        extra = "".join(f" {k}={v:g}" for k, v in self.overrides)
        return f"{self.hand} × {self.mapping}{extra}" + (" (sweep)" if self.kind == "sweep" else "")


def run_job(job: Job) -> dict[str, Any]:
    """One job: its metric entries and, for the report, gain series and the poses at the snapshot moments."""
    started = time.perf_counter()
    primary, target = load_hand(job.settings.primary), load_hand(job.hand)
    mapper = make_mapper(primary, target, job.mapping, dict(job.overrides))
    reference = make_mapper(primary, target, "distance")
    quality = Quality(primary, target)
    out: dict[str, Any] = {
        "kind": job.kind,
        "hand": job.hand,
        "mapping": job.mapping,
        "overrides": dict(job.overrides),
        "parameters": mapper.params.as_dict(),
        "workspace_from_cache": mapper.workspace_from_cache,
        "entries": [],
        "tip_contacts": [],
        "series": {},
        "snapshots": [],
        "runs": {},
        "borrows": job.borrows,
        "collision_effect": [],
    }
    for experiment in job.experiments:
        t0 = time.perf_counter()
        trace = run(mapper, reference, experiment, job.settings)
        out["entries"].extend(trace_metrics(trace, quality))
        out["runs"][experiment] = {
            "frames": len(trace.t),
            "seconds": time.perf_counter() - t0,
            "mapper_compute_us_median": float(np.median(trace.compute_us)),
            "ik_converged_fraction": float(trace.converged.mean()),
        }
        if job.kind == "sweep":
            continue
        if experiment == "tip_to_tip":
            out["tip_contacts"] = tip_contacts(trace, quality)
            if job.collision_compare and mapper.collisions is not None:
                out["collision_effect"] = collision_effect(job, trace, quality, reference)
            out["series"] = {
                "fingers": list(trace.fingers),
                "t": trace.t,
                "k": trace.k,
                "k_reference": trace.k_reference,
            }
        for label, i in trace.snapshots.items():
            out["snapshots"].append(
                {
                    "experiment": experiment,
                    "label": label,
                    "t": float(trace.t[i]),
                    "q_command": trace.q_command[i].copy(),
                    "q_sim": None if trace.q_sim is None else trace.q_sim[i].copy(),
                    "object": None if trace.obj is None else asdict(trace.obj),
                }
            )
    if job.figures and out["snapshots"]:
        from shared.apps.evaluation.plots import hands_figure  # matplotlib only where a figure is drawn

        path = Path(job.figures) / f"hands_{job.hand}_{job.mapping}.png"
        out["figure"] = str(hands_figure(target, job.mapping, out["snapshots"], path))
    out["seconds"] = time.perf_counter() - started
    return out


def collision_effect(job: Job, trace: Any, quality: Quality, reference: Any) -> list[dict[str, Any]]:
    """The tip-to-tip metrics of `trace` (the collision step on) beside those of the same run with it off, per
    metric: command and simulated values, on and off, and the per-finger smallest commanded tip gap while the
    PH tips touch (the pinch the step must keep)."""
    primary, target = load_hand(job.settings.primary), load_hand(job.hand)
    without = make_mapper(primary, target, job.mapping, {**dict(job.overrides), "collision_avoidance": False})
    off = run(without, reference, "tip_to_tip", job.settings)
    on_entries = {e["metric"]: e for e in trace_metrics(trace, quality)}
    off_entries = {e["metric"]: e for e in trace_metrics(off, quality)}
    rows = []
    for metric in PHASE_METRICS:
        a, b = on_entries[metric], off_entries[metric]
        rows.append(
            {
                "hand": job.hand,
                "mapping": job.mapping,
                "metric": metric,
                "with_step": a["value"],
                "without_step": b["value"],
                "with_step_sim": a["value_sim"],
                "without_step_sim": b["value_sim"],
            }
        )
    n = min(len(trace.q_command), len(off.q_command))  # (the same frames: the motion's, with no object to stop it)
    on_q, off_q = trace.q_command[:n], off.q_command[:n]
    gaps_on = {c["finger"]: c["gap_command_mm_min"] for c in tip_contacts(trace, quality)}
    gaps_off = {c["finger"]: c["gap_command_mm_min"] for c in tip_contacts(off, quality)}
    rows.append(
        {
            "hand": job.hand,
            "mapping": job.mapping,
            "metric": "tip_gap_command_mm_min",
            "with_step": gaps_on,
            "without_step": gaps_off,
            "commands_changed_percent": 100.0 * float(np.mean(np.any(on_q != off_q, axis=1))),
            "largest_change_rad": float(np.abs(on_q - off_q).max()),
        }
    )
    return rows


# --- planning and running ---------------------------------------------------------------------------------------


def main_jobs(config: EvalConfig, figures: str | None = None) -> list[Job]:
    """One job per hand and mapping; each draws its hand figure into `figures` (drawing is spread over the
    workers and overlaps the other runs), except a job that borrows a run, whose figure a worker draws once the
    lender's result is in (`evaluate`)."""
    jobs = []
    for h in config.hands:
        provider = sphere_provider(config.mappings) if "sphere" in config.experiments else None
        for m in config.mappings:
            if provider is not None and m != provider and m in HYBRIDS:
                own = tuple(e for e in config.experiments if e != "sphere")
                jobs.append(
                    Job(
                        "main",
                        h,
                        m,
                        own,
                        config.settings,
                        borrows=(("sphere", provider),),
                        collision_compare=config.collision_compare,
                    )
                )
            else:
                jobs.append(
                    Job(
                        "main",
                        h,
                        m,
                        config.experiments,
                        config.settings,
                        figures=figures,
                        collision_compare=config.collision_compare,
                    )
                )
    return jobs


def sphere_provider(mappings: Sequence[str]) -> str | None:
    """The mapping whose sphere run stands for the joint mapping's and both hybrids': the hybrids enforce the
    joint mapping there (`runner.plan`), so the three command the same joints frame by frame and the simulator
    does the same (asserted in tests/test_eval_grasps.py); the first of joint, distance, workspace selected."""
    return next((m for m in ("joint", *HYBRIDS) if m in mappings), None)


def share_sphere(config: EvalConfig, results: list[dict[str, Any]]) -> None:
    """Give every job that borrows a run the lender's entries, run record and snapshots (`borrow`)."""
    by_pair = {(r["hand"], r["mapping"]): r for r in results if r["kind"] == "main"}
    for result in results:
        if result.get("borrows") and not result.get("borrowed"):
            borrow(config, result, by_pair)


def borrow(config: EvalConfig, result: dict[str, Any], by_pair: dict[tuple[str, str], dict[str, Any]]) -> bool:
    """Give a job that borrows runs the lenders' entries (relabelled with the borrower's mapping, the joint
    mapping as the one enforced), run records and snapshots, in experiment order; False (nothing done) while a
    lender's result is not in `by_pair` ((hand, mapping) -> result)."""
    lenders = [(e, by_pair.get((result["hand"], m))) for e, m in result.get("borrows", ())]
    if any(lender is None for _, lender in lenders):
        return False
    for (experiment, lender_mapping), (_, lender) in zip(result["borrows"], lenders, strict=True):
        assert lender is not None  # (checked above)
        for entry in lender["entries"]:
            if entry["experiment"] == experiment:
                result["entries"].append({**entry, "mapping": result["mapping"], "enforced_mapping": "joint"})
        result["runs"][experiment] = {**lender["runs"][experiment], "run_by": lender_mapping}
        result["snapshots"] += [s for s in lender["snapshots"] if s["experiment"] == experiment]
    rank = {e: i for i, e in enumerate(config.experiments)}
    result["snapshots"].sort(key=lambda s: rank[s["experiment"]])  # stable: each experiment's own order
    result["runs"] = {e: result["runs"][e] for e in config.experiments if e in result["runs"]}
    result["borrowed"] = True
    return True


def draw_hand_figure(hand: str, mapping: str, snapshots: list[dict[str, Any]], path: str) -> str:
    """A borrowing job's hand figure, drawn in a worker once it has the lent snapshots."""
    from shared.apps.evaluation.plots import hands_figure  # matplotlib only where a figure is drawn

    return str(hands_figure(load_hand(hand), mapping, snapshots, Path(path)))


def sweep_jobs(config: EvalConfig) -> tuple[list[Job], list[dict[str, Any]]]:
    """The distinct sweep runs, and every sweep point with the run (or main job) that provides it.

    Points whose parameters equal another point's or a main job's (the defaults) are run once.
    """
    if not config.sweep:
        return [], []
    target = load_hand(config.sweep_hand)
    settings = RunSettings(**{**asdict(config.settings), "simulate": False})  # tip-to-tip: no object, no feedback
    jobs: dict[tuple, Job] = {}
    points = []
    main_keys = set()
    if config.sweep_hand in config.hands and "tip_to_tip" in config.experiments:
        for mapping in config.mappings:
            main_keys.add(_key(resolve_parameters(target.config.mapping, {"mode": mapping}).as_dict()))
    for parameter, (mapping, values) in config.sweep_values.items():
        for value in values:
            overrides = {parameter: value}
            try:
                params = resolve_parameters(target.config.mapping, {**overrides, "mode": mapping}).as_dict()
            except HandmapError:  # e.g. r_in >= r_out: not a valid point
                continue
            key = _key(params)
            points.append({"parameter": parameter, "value": value, "mapping": mapping, "key": key})
            if key not in main_keys and key not in jobs:
                jobs[key] = Job("sweep", config.sweep_hand, mapping, ("tip_to_tip",), settings, ((parameter, value),))
    return list(jobs.values()), points


def _key(params: dict[str, Any]) -> tuple:
    return tuple(sorted(params.items()))


class Progress:
    """One line per finished job on stderr (rewritten in place on a terminal)."""

    def __init__(self, total: int, stream: TextIO | None = None, quiet: bool = False):
        self.total, self.done = total, 0
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.started = time.perf_counter()
        self.tty = self.stream.isatty()

    def show(self, text: str) -> None:
        if self.quiet:
            return
        elapsed = time.perf_counter() - self.started
        line = f"eval [{self.done:>3}/{self.total}] {elapsed:6.1f} s  {text}"
        if self.tty:
            print("\r\033[K" + line, end="", file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)

    def finished(self, result: dict[str, Any]) -> None:
        self.done += 1
        label = f"{result['hand']} × {result['mapping']}"
        if result["overrides"]:
            label += " sweep " + " ".join(f"{k}={v:g}" for k, v in result["overrides"].items())
        self.show(f"{label} done in {result['seconds']:.1f} s")

    def close(self) -> None:
        if self.tty and not self.quiet:
            print(file=self.stream, flush=True)


def execute(
    jobs: Sequence[Job],
    processes: int,
    on_result: Callable[[dict[str, Any]], None],
    drawable: Callable[[dict[str, Any]], list[tuple[dict[str, Any], tuple]]] | None = None,
) -> list[dict]:
    """Run the jobs (the longest first), on `processes` spawned workers when more than one. `drawable(result)`,
    after each result: the figures that result made possible, as (result, `draw_hand_figure` arguments), drawn
    in the workers beside the runs still going; each result gets its "figure"."""
    ordered = sorted(jobs, key=_cost, reverse=True)
    results: list[dict] = []
    if processes <= 1 or len(ordered) <= 1:
        for job in ordered:
            results.append(run_job(job))
            on_result(results[-1])
            for result, args in drawable(results[-1]) if drawable else ():
                result["figure"] = draw_hand_figure(*args)
        return results
    compiled.prepare()  # here, once: not in every worker at the same time
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(min(processes, len(ordered))) as pool:
        drawing = []
        for result in pool.imap_unordered(run_job, ordered, chunksize=1):
            results.append(result)
            on_result(result)
            drawing += [(r, pool.apply_async(draw_hand_figure, args)) for r, args in (drawable or _none)(result)]
        for result, task in drawing:
            result["figure"] = task.get()
    return results


def _none(_: dict[str, Any]) -> list:
    return []


def _cost(job: Job) -> float:
    """A rough relative cost, to start the long jobs first (the last job to finish sets the wall time)."""
    per_mapping = {"joint": 1.0, "cartesian": 2.2, "distance": 1.9, "workspace": 2.0}
    per_hand = {"three_finger": 0.8, "allegro": 1.0, "dlr_hit2": 1.4, "ubhand4": 1.3}
    seconds = {"tip_to_tip": 14.0, "sphere": 4.5, "cylinder": 3.5}
    base = sum(seconds.get(e, 5.0) for e in job.experiments)
    return base * per_mapping.get(job.mapping, 2.0) * per_hand.get(job.hand, 1.2) * (1.0 if job.kind == "main" else 0.6)


def evaluate(config: EvalConfig, progress: Progress | None = None, figures: str | None = None) -> dict[str, Any]:
    """Run everything; returns the raw job results, the sweep points and the wall time [s]. With `figures`, a
    folder, every main job draws its hand figure there."""
    check_config(config)
    started = time.perf_counter()
    jobs = main_jobs(config, figures)
    extra, points = sweep_jobs(config)
    progress = progress or Progress(len(jobs) + len(extra))
    progress.total = len(jobs) + len(extra)
    progress.show(
        f"{len(config.hands)} hands × {len(config.mappings)} mappings × {len(config.experiments)} experiments"
        + (f" + {len(extra)} sweep runs" if extra else "")
        + f" on {min(config.jobs, len(jobs) + len(extra))} process(es)"
    )
    by_pair: dict[tuple[str, str], dict[str, Any]] = {}
    waiting: list[dict[str, Any]] = []

    def drawable(result: dict[str, Any]) -> list[tuple[dict[str, Any], tuple]]:
        """The borrowing jobs whose runs are all in once `result` is: their runs shared, their figures to draw."""
        if result["kind"] != "main":
            return []
        by_pair[(result["hand"], result["mapping"])] = result
        if result.get("borrows"):
            waiting.append(result)
        ready = [r for r in waiting if borrow(config, r, by_pair)]
        waiting[:] = [r for r in waiting if r not in ready]
        return [
            (r, (r["hand"], r["mapping"], r["snapshots"], str(Path(figures) / f"hands_{r['hand']}_{r['mapping']}.png")))
            for r in ready
            if figures and r["snapshots"]
        ]

    results = execute([*jobs, *extra], config.jobs, progress.finished, drawable)
    share_sphere(config, results)  # (every borrower already has its runs, unless a lender was not selected)
    progress.close()
    return {
        "main": [r for r in results if r["kind"] == "main"],
        "sweep_runs": [r for r in results if r["kind"] == "sweep"],
        "sweep_points": points,
        "wall_s": time.perf_counter() - started,
    }


def sweep_table(config: EvalConfig, raw: dict[str, Any]) -> list[dict[str, Any]]:
    """The sweep points with their two tip-to-tip metrics, from their own run or the main job they equal."""
    by_key: dict[tuple, dict] = {}
    for result in [*raw["main"], *raw["sweep_runs"]]:
        if result["hand"] == config.sweep_hand:
            by_key.setdefault(_key(result["parameters"]), result)
    rows = []
    for point in raw["sweep_points"]:
        result = by_key[point["key"]]
        values = {
            e["metric"]: e["value"]
            for e in result["entries"]
            if e["experiment"] == "tip_to_tip" and e["metric"] in PHASE_METRICS
        }
        rows.append(
            {
                "hand": config.sweep_hand,
                "mapping": point["mapping"],
                "parameter": point["parameter"],
                "value": point["value"],
                **{m: values.get(m) for m in PHASE_METRICS},
            }
        )
    return rows


def ordered_entries(config: EvalConfig, results: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Metric entries in hand, mapping, experiment order (whatever order the jobs finished in)."""
    entries = [e for r in results for e in r["entries"]]
    rank = {
        "hand": {h: i for i, h in enumerate(config.hands)},
        "mapping": {m: i for i, m in enumerate(config.mappings)},
        "experiment": {x: i for i, x in enumerate(config.experiments)},
    }
    return sorted(
        entries,
        key=lambda e: (rank["hand"][e["hand"]], rank["mapping"][e["mapping"]], rank["experiment"][e["experiment"]]),
    )
