"""`handmap eval`: the lock-step evaluation end to end on one hand, its outputs, and its argument errors.

The end-to-end run uses the 3-fingered hand with the two baselines: the joint baseline's joint error is 0 by
construction, and the pure Cartesian baseline closes the thumb–index pinch there. (On Allegro the pure Cartesian
baseline does not close it — recorded below as a strict xfail.)
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from shared.apps.cli.main import main
from shared.apps.evaluation.metrics import METRICS, PHASE_METRICS
from shared.apps.evaluation.runner import EXPERIMENTS

HAND = "three_finger"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _strict_json(path: Path) -> dict:
    def reject(constant: str) -> None:
        raise AssertionError(f"{path.name} holds {constant}")

    return json.loads(path.read_text(), parse_constant=reject)


@pytest.fixture(scope="module")
def evaluation(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("eval")
    argv = ["eval", "--hands", HAND, "--mappings", "joint,cartesian", "--out", str(out), "--jobs", "1", "--quiet"]
    assert main(argv) == 0
    return out


@pytest.fixture(scope="module")
def results(evaluation: Path) -> dict:
    return _strict_json(evaluation / "results.json")


@pytest.mark.slow  # runs experiments
def test_results_have_every_field_with_finite_values(results: dict) -> None:
    assert results["hands"] == [HAND]
    assert results["mappings"] == ["joint", "cartesian"]
    entries = results["results"]
    assert {(e["mapping"], e["metric"]) for e in entries} == {(m, x) for m in ("joint", "cartesian") for x in METRICS}
    for e in entries:
        assert e["hand"] == HAND and e["experiment"] in EXPERIMENTS and e["metric"] in METRICS
        values = [e["value"], *e["per_finger"].values()]
        if any(v is None for v in values):
            assert e.get("note"), f"{e['mapping']} {e['metric']}: a null without a note"
        assert all(math.isfinite(v) for v in values if v is not None)
        assert e["value"] is not None or e.get("grasped") is False  # only a grasp that did not happen has none
    for mapping in ("joint", "cartesian"):
        params = results["parameters"]["mapping"][HAND][mapping]
        assert params["mode"] == mapping and {"r_in", "r_out", "s"} <= set(params)
    evaluation = results["parameters"]["evaluation"]
    assert evaluation["frame_rate"] > 0 and evaluation["steps_per_frame"] >= 1
    assert results["software"]["handmap"] and results["software"]["pybullet"]
    assert results["timing"]["wall_s"] > 0


@pytest.mark.slow  # runs experiments
def test_the_collision_steps_effect_is_reported_per_hand_and_mapping(results: dict, evaluation: Path) -> None:
    rows = results["collision_effect"]
    pairs = {(r["hand"], r["mapping"]) for r in rows}
    assert pairs == {(HAND, "joint"), (HAND, "cartesian")}
    by = {(r["mapping"], r["metric"]): r for r in rows}
    # without the step the joint baseline's command is the joint map itself: no joint error at all
    assert by[("joint", "joint_error_cartesian_phase")]["without_step"] == 0.0
    for mapping in ("joint", "cartesian"):
        for metric in (*PHASE_METRICS, "tip_gap_command_mm_min"):
            assert by[(mapping, metric)]["with_step"] is not None
        changed = by[(mapping, "tip_gap_command_mm_min")]
        assert 0.0 <= changed["commands_changed_percent"] <= 100.0 and changed["largest_change_rad"] >= 0.0
    assert "## The collision step's effect" in (evaluation / "report.md").read_text()


@pytest.mark.slow  # runs experiments
def test_joint_baseline_has_zero_joint_error(results: dict) -> None:
    """The joint baseline's command is the joint map itself, so its joint error is exactly 0 on every finger; its
    cylinder pinch never closes on the rod, so there is no grasp to measure it at."""
    for e in results["results"]:
        if e["mapping"] == "joint" and e["metric"] == "joint_error_cartesian_phase":
            assert e["value"] == 0.0 and all(v == 0.0 for v in e["per_finger"].values())
    cylinder = next(e for e in results["results"] if e["mapping"] == "joint" and e["experiment"] == "cylinder")
    assert not cylinder["grasped"] and cylinder["value"] is None and cylinder["note"].startswith("no grasp")
    windows = [e for e in results["results"] if e["metric"] == "joint_error_cartesian_phase"]
    assert all(n > 0 for e in windows for n in e["frames"].values()), "the distance-based k = 1 window is empty"


@pytest.mark.slow  # runs experiments
def test_cartesian_baseline_closes_the_pinch(results: dict) -> None:
    """While the PH thumb and index tips touch, the TH's (3-fingered hand) are within a fraction of a mm."""
    contact = next(c for c in results["tip_contacts"] if c["mapping"] == "cartesian" and c["finger"] == "index")
    assert contact["frames"] > 50
    assert contact["gap_command_mm_min"] < 0.1 and contact["gap_command_mm_mean"] < 0.5
    joint = next(c for c in results["tip_contacts"] if c["mapping"] == "joint" and c["finger"] == "index")
    assert joint["gap_command_mm_min"] > 10.0  # the joint map does not pinch: the window means something


@pytest.mark.slow  # runs experiments
def test_grasps_stop_the_primary_fingers(results: dict) -> None:
    sphere = next(e for e in results["results"] if e["experiment"] == "sphere" and e["mapping"] == "joint")
    assert sphere["held"] and set(sphere["held"]) <= set(sphere["contact_time_s"])
    assert sphere["object"]["shape"] == "sphere"
    cylinder = next(e for e in results["results"] if e["experiment"] == "cylinder" and e["mapping"] == "cartesian")
    assert cylinder["grasped"] and {"thumb", "index"} <= set(cylinder["held"])
    grasps = {(g["mapping"], g["experiment"]): g for g in results["grasps"]}
    assert set(grasps) == {(m, x) for m in ("joint", "cartesian") for x in ("sphere", "cylinder")}
    for (mapping, experiment), g in grasps.items():
        assert g["grasped"] == all(f in g["touching"] for f in g["grasp_fingers"])
        cell = results["grasp_success"][experiment][mapping]
        assert cell == {"grasped": int(g["grasped"]), "runs": 1}


@pytest.mark.slow  # runs experiments
def test_report_and_valid_pngs(evaluation: Path) -> None:
    from matplotlib.image import imread

    report = (evaluation / "report.md").read_text()
    pngs = sorted(evaluation.glob("*.png"))
    names = {p.name for p in pngs}
    assert {"gains.png", "metrics.png", f"hands_{HAND}_joint.png", f"hands_{HAND}_cartesian.png"} <= names
    for png in pngs:
        assert png.read_bytes()[:8] == PNG_SIGNATURE
        image = imread(png)
        height, width = image.shape[:2]
        assert image.ndim == 3 and width >= 1600 and height >= 500, f"{png.name}: {width}×{height} px"
        assert f"]({png.name})" in report
    for metric in METRICS:
        assert metric in report
    # The hand figures' caption names the objects they draw (this run has both grasps) and no other.
    caption = report.split("## The hands at contact and grasp", 1)[1].strip().splitlines()[0]
    assert "brown wireframe: the grasp's object (sphere, cylinder)" in caption, caption


def test_hand_figure_without_an_object_has_no_object_in_its_caption(tmp_path: Path) -> None:
    from matplotlib.image import imread

    from shared.apps.evaluation.plots import DPI, drawn_objects, hands_figure
    from shared.apps.evaluation.report import hands_caption
    from shared.models.hands import load_hand

    hand = load_hand(HAND)
    q = hand.neutral()
    snapshots = [{"label": f"contact {i}", "t": float(i), "q_command": q, "q_sim": q, "object": None} for i in (1, 2)]
    assert drawn_objects(snapshots) == []
    assert "brown" not in hands_caption(drawn_objects(snapshots)) and "object" not in hands_caption([])
    path = hands_figure(hand, "joint", snapshots, tmp_path / "hands.png")
    height, width = imread(path).shape[:2]
    assert width >= 1000 and height >= 500 and DPI >= 150


@pytest.mark.graph  # process level: the sweep's worker processes
def test_sweep_in_worker_processes(tmp_path: Path) -> None:
    """A tiny sweep on spawned workers: its default point is the main run's, the other its own run, and a run in
    a worker gives what the same run gives in this process."""
    from shared.apps.evaluation.report import write_figures
    from shared.apps.evaluation.results import build_results
    from shared.apps.evaluation.runner import RunSettings
    from shared.apps.evaluation.suite import EvalConfig, Progress, evaluate, run_job, sweep_jobs

    config = EvalConfig(
        hands=(HAND,),
        mappings=("distance",),
        experiments=("tip_to_tip",),
        settings=RunSettings(frame_rate=100.0),
        sweep=True,
        sweep_hand=HAND,
        sweep_values={"r_in": ("distance", (0.015, 0.025))},
        jobs=2,
    )
    raw = evaluate(config, Progress(0, quiet=True))
    results = build_results(config, raw)
    points = results["sweep"]["points"]
    assert [p["value"] for p in points] == [0.015, 0.025]
    main_value = results["results"][0]["value"]
    assert points[0]["joint_error_cartesian_phase"] == main_value
    assert points[1]["joint_error_cartesian_phase"] != main_value
    (job,) = sweep_jobs(config)[0]
    here = run_job(job)
    assert here["entries"] == raw["sweep_runs"][0]["entries"]
    figures = write_figures(results, raw, tmp_path)
    assert figures["sweep"].read_bytes()[:8] == PNG_SIGNATURE


@pytest.mark.slow  # runs experiments
def test_allegro_cartesian_baseline_closes_the_pinch() -> None:
    """Every finger follows the thumb at once (k ≡ 1); the thumb still meets the finger it is pinching (the
    IK weighs each finger's task by its PH proximity to the thumb)."""
    from shared.apps.evaluation.runner import RunSettings, run_named
    from shared.models.hands import load_hand

    trace = run_named("allegro", "cartesian", "cylinder", RunSettings(simulate=False))  # no object: the full pinch
    th = load_hand("allegro")
    tips = th.tip_positions(trace.q_command[-1])
    assert np.linalg.norm(tips[th.fingers.index("index")] - tips[th.fingers.index("thumb")]) < 1e-3


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--hands", "no_such_hand"], "unknown hand 'no_such_hand'"),
        (["--hands", "paradigmatic"], "not a target hand"),
        (["--mappings", "joint,bogus"], "unknown mapping 'bogus'"),
        (["--experiments", "juggling"], "unknown experiment 'juggling'"),
        (["--rate", "300"], "must be an integer"),
        (["--jobs", "0"], "jobs must be at least 1"),
    ],
)
def test_bad_arguments_exit_non_zero_with_a_message(tmp_path: Path, capsys, argv: list[str], message: str) -> None:
    out = tmp_path / "out"
    assert main(["eval", *argv, "--out", str(out), "--quiet"]) != 0
    assert message in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.graph  # process level: the figures drawn in the worker processes
def test_a_borrowing_jobs_figure_is_drawn_in_a_worker(tmp_path: Path) -> None:
    """The distance job borrows the joint job's sphere run: once both are in, a worker draws its hand figure
    (with the lent sphere snapshot), so nothing is left to draw after the runs."""
    from shared.apps.evaluation.runner import RunSettings
    from shared.apps.evaluation.suite import EvalConfig, Progress, evaluate

    config = EvalConfig(
        hands=(HAND,),
        mappings=("joint", "distance"),
        experiments=("sphere",),
        settings=RunSettings(frame_rate=100.0),
        sweep=False,
        jobs=2,
    )
    raw = evaluate(config, Progress(0, quiet=True), figures=str(tmp_path))
    by_mapping = {r["mapping"]: r for r in raw["main"]}
    borrower = by_mapping["distance"]
    assert borrower["borrowed"] and borrower["runs"]["sphere"]["run_by"] == "joint"
    assert [s["experiment"] for s in borrower["snapshots"]] == ["sphere"]
    assert [e["mapping"] for e in borrower["entries"]] == ["distance"] * len(borrower["entries"])
    for mapping, result in by_mapping.items():
        path = Path(result["figure"])
        assert path == tmp_path / f"hands_{HAND}_{mapping}.png" and path.read_bytes()[:8] == PNG_SIGNATURE
