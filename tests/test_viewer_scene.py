"""The live view as a user sees it, asserted on the .rrd: a two-target-hand session through the metrics logger's
node (primary frames of the cylinder scenario, mappings with joint-mapped fingers, simulated states with contacts
and receipts, status messages), read back with Rerun's own reader.

One look must answer: do the tips meet (targets only where k > 0, at their place; the scenario's object where the
simulator puts it; contacts), how fast is it (latency percentiles, stream rates), is anything late (p99 that a rare
spike does not flatten p50); and the blueprint frames every hand from the start.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from shared.algorithms.simulation.scenarios import grasp_object
from shared.apps.viewer import HandViewer, add_sink_arguments, paths, start_recording
from shared.apps.viewer.blueprint import SCENE_BACKGROUND, VIEW_FOV_Y
from shared.apps.viewer.hand_model import PRIMARY_COLOR, TARGET_COLORS
from shared.models.hands import load_hand
from shared.nodes.metrics import MetricsNode
from shared.wire.messages import CommandReceipt, HandJoints, HandState, MappingInfo, ServiceStatus, Stamper
from shared.wire.transport.keys import Keys

T0 = 1_800_000_000_000_000_000  # [ns]
PERIOD = 2_000_000  # [ns] 500 Hz
FRAMES = 1500  # 3 s
TARGETS = ("allegro", "dlr_hit2")
SELF_LINKS = ("index_link3", "middle_link3")  # a self-contact the simulator reports (by name: the viewer draws it)
SPIKE_EVERY = 400  # one command in 400 is 250 ms late
TYPICAL_US, SPIKE_US = 800.0, 250_000.0


def _k(n_fingers: int) -> list[float]:
    """The thumb and index Cartesian (k = 1, 0.5), the other fingers joint-mapped (k = 0)."""
    return [1.0, 0.5] + [0.0] * (n_fingers - 2)


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> dict:
    keys = Keys("v")
    rrd = tmp_path_factory.mktemp("scene") / "session.rrd"
    parser = argparse.ArgumentParser()
    add_sink_arguments(parser)
    rec = start_recording(parser.parse_args([]), "handmap_test_scene", rrd)
    hands = [load_hand("paradigmatic"), *(load_hand(h) for h in TARGETS)]
    node = MetricsNode(keys, {}, "paradigmatic")
    node.attach_viewer(HandViewer(hands, rec))
    source, mapper, sim, status = Stamper("source"), Stamper("mapper"), Stamper("sim"), Stamper("status")
    ph = hands[0]
    for i in range(FRAMES):
        t = T0 + i * PERIOD
        frame = HandJoints(hand=ph.name, positions=ph.neutral().tolist(), scenario="cylinder")
        source.stamp(frame, t)
        node.on_message(keys.ph_joints, frame.SerializeToString(), t)
        for kin in hands[1:]:
            info = MappingInfo(hand=kin.name, mode="hybrid", primary_hand=ph.name)
            info.lineage.source_stamp_ns = t
            tips = kin.tip_positions(kin.neutral())
            for finger, k, tip in zip(kin.fingers, _k(len(kin.fingers)), tips):
                f = info.fingers.add(finger=finger, k=k)
                if k > 0:  # as the mapper does: a joint-mapped finger's target is left at (0, 0, 0)
                    f.target.x, f.target.y, f.target.z = (float(v) for v in tip)
            mapper.stamp(info, t + 300_000)
            node.on_message(keys.mapping(kin.name), info.SerializeToString(), t + 300_000)
            state = HandState(hand=kin.name, positions=kin.neutral().tolist())
            for j, (finger, tip) in enumerate(zip(kin.fingers, tips)):
                fs = state.fingers.add(finger=finger)
                fs.tip_position.x, fs.tip_position.y, fs.tip_position.z = (float(v) for v in tip)
                if j < 2:  # thumb and index pinch the rod
                    fs.touching.extend(["cylinder", kin.fingers[1 - j]])
                    fs.normal_force_n = 1.5
            if i % 2:  # every other state: the index against the middle finger, 0.3 mm deep
                contact = state.self_contacts.add(link_a=f"{SELF_LINKS[0]}", link_b=f"{SELF_LINKS[1]}", depth_m=3e-4)
                contact.position.x, contact.position.y, contact.position.z = (float(v) for v in tips[1])
            late = SPIKE_US if i % SPIKE_EVERY == SPIKE_EVERY - 1 else TYPICAL_US
            receipt = CommandReceipt(command_stamp_ns=t + 400_000, received_ns=t + round(late * 1e3))
            receipt.lineage.source_stamp_ns = t
            receipt.lineage.mapper_received_ns = t + 100_000
            receipt.lineage.mapper_compute_ns = 200_000
            state.receipts.append(receipt)
            sim.stamp(state, t + 900_000)
            node.on_message(keys.state(kin.name), state.SerializeToString(), t + 900_000)
        if i % 500 == 0:  # 1 Hz
            msg = ServiceStatus(service="sim-allegro")
            status.stamp(msg, t)
            node.on_message(keys.status("sim-allegro"), msg.SerializeToString(), t)
    node.viewer.close()
    assert node.rejections.total == 0
    chunks = defaultdict(list)
    for chunk in RrdReader(rrd).stream().to_chunks():
        chunks[chunk.entity_path].append(chunk)
    return {"rrd": rrd, "chunks": chunks, "hands": {h.name: h for h in hands}, "viewer": node.viewer}


def _rows(chunks: list, column: str) -> list:
    """The values of one component column, row by row, over the temporal chunks (in time order)."""
    out = []
    for c in sorted((c for c in chunks if not c.is_static), key=_first_time):
        batch = c.to_record_batch()
        name = next((n for n in batch.schema.names if n.endswith(column)), None)
        if name is not None:  # (a Clear's chunk has none)
            out.extend(batch.column(name).to_pylist())
    return out


def _first_time(chunk) -> int:
    return chunk.to_record_batch().column(paths.TIMELINE).cast("int64")[0].as_py()


def _static(chunks: list, column: str) -> list:
    for c in chunks:
        if c.is_static:
            batch = c.to_record_batch()
            for name in batch.schema.names:
                if name.endswith(column):
                    return batch.column(name).to_pylist()[0]
    raise AssertionError(f"no static {column}")


@pytest.mark.parametrize("hand", TARGETS)
def test_targets_only_where_k_is_positive_and_at_their_place(session: dict, hand: str) -> None:
    kin = session["hands"][hand]
    chunks = session["chunks"][paths.tip_targets(hand)]
    positions, labels = _rows(chunks, "positions"), _rows(chunks, "labels")
    assert 80 <= len(positions) <= 3 * 30 + 1  # decimated to 30 Hz
    tips = kin.tip_positions(kin.neutral())
    for row, names in zip(positions, labels):
        assert names == list(kin.fingers[:2])  # the k > 0 fingers, none of the joint-mapped ones
        np.testing.assert_allclose(row, tips[:2], atol=1e-6)
        assert np.linalg.norm(np.array(row), axis=1).min() > 0.02, "a target at the palm"


@pytest.mark.parametrize("hand", TARGETS)
def test_targets_are_labelled_and_coloured_as_their_fingers_gain_lines(session: dict, hand: str) -> None:
    chunks = session["chunks"][paths.tip_targets(hand)]
    assert _static(chunks, "show_labels") == [True]  # the finger names are drawn, not only on hover
    gain_colors = _static(session["chunks"][paths.gains(hand)], "SeriesLines:colors")
    for colors in _rows(chunks, "Points3D:colors"):
        assert colors == gain_colors[:2]  # thumb and index: the colours of their k lines, not the hand's


@pytest.mark.parametrize("hand", TARGETS)
def test_the_scenario_object_is_where_the_simulator_places_it(session: dict, hand: str) -> None:
    chunks = session["chunks"][paths.hand_object(hand)]
    obj = grasp_object("cylinder", hand)
    (centre,) = [c for c in _rows(chunks, "centers") if c]
    np.testing.assert_allclose(centre[0], obj.position, atol=1e-6)
    assert _rows(chunks, "radii")[-1] == [pytest.approx(obj.radius)]
    assert _rows(chunks, "lengths")[-1] == [pytest.approx(obj.length)]
    assert _static(chunks, "CoordinateFrame:frame") == [paths.hand_frame(hand)]


@pytest.mark.parametrize("hand", TARGETS)
def test_contacts_are_drawn_and_their_forces_plotted(session: dict, hand: str) -> None:
    kin = session["hands"][hand]
    rows = _rows(session["chunks"][paths.hand_contacts(hand)], "positions")
    assert rows and all(len(r) == 2 for r in rows)  # the two touching tips
    np.testing.assert_allclose(rows[-1], kin.tip_positions(kin.neutral())[:2], atol=1e-6)
    forces = session["chunks"][paths.contact_force(hand)]
    names = _series_names(forces)
    assert names == [f"{hand} {f}" for f in kin.fingers]


@pytest.mark.parametrize("hand", TARGETS)
def test_self_contacts_are_marked_where_the_links_touch(session: dict, hand: str) -> None:
    kin = session["hands"][hand]
    chunks = session["chunks"][paths.hand_self_contacts(hand)]
    rows = _rows(chunks, "positions")
    assert rows and {len(r) for r in rows} == {0, 1}  # drawn while in contact, cleared when not
    np.testing.assert_allclose(next(r for r in rows if r)[0], kin.tip_positions(kin.neutral())[1], atol=1e-6)
    labels = [label for row in _rows(chunks, "labels") for label in row]
    assert labels and set(labels) == {f"{SELF_LINKS[0]} – {SELF_LINKS[1]} (0.30 mm deep)"}
    assert _static(chunks, "CoordinateFrame:frame") == [paths.hand_frame(hand)]


def _series_names(chunks: list) -> list[str]:
    for c in chunks:
        if c.is_static:
            batch = c.to_record_batch()
            for name in batch.schema.names:
                if name.endswith("SeriesLines:names"):
                    return batch.column(name).to_pylist()[0]
    raise AssertionError("no series names")


def _series_colors(chunks: list) -> list[int]:
    for c in chunks:
        if c.is_static:
            batch = c.to_record_batch()
            for name in batch.schema.names:
                if name.endswith("SeriesLines:colors"):
                    return batch.column(name).to_pylist()[0]
    raise AssertionError("no series colours")


def test_gains_are_named_by_hand_and_finger_with_distinct_colours(session: dict) -> None:
    all_names = []
    for hand in TARGETS:
        chunks = session["chunks"][paths.gains(hand)]
        names = _series_names(chunks)
        assert names == [f"{hand} {f}" for f in session["hands"][hand].fingers]
        colors = _series_colors(chunks)
        assert len(set(colors)) == len(colors)
        all_names += names
    assert len(set(all_names)) == len(all_names)


@pytest.mark.parametrize("hand", TARGETS)
def test_latency_percentiles_keep_typical_values_readable(session: dict, hand: str) -> None:
    chunks = session["chunks"][paths.latency_typical(hand)]
    assert _series_names(chunks) == [f"{hand} end-to-end p50", f"{hand} end-to-end p90"]
    rows = _rows(chunks, "scalars")
    assert len(rows) >= 5  # one per 0.5 s of a 3 s session
    np.testing.assert_allclose(rows, TYPICAL_US)  # the 250 ms spikes move neither p50 nor p90: their axis stays
    worst = session["chunks"][paths.latency_worst(hand)]
    assert _series_names(worst) == [f"{hand} end-to-end p99", f"{hand} end-to-end max"]
    assert max(r[1] for r in _rows(worst, "scalars")) == pytest.approx(SPIKE_US)  # and the spikes show beside
    raw = _rows(session["chunks"][paths.latencies(("end_to_end",), hand)], "scalars")
    assert max(r[-1] for r in raw) == pytest.approx(SPIKE_US)  # every command is still in the raw series


def test_rates_are_sampled_each_second_and_status_streams_kept_apart(session: dict) -> None:
    chunks = session["chunks"]
    rows = _rows(chunks[paths.rate("ph/joints")], "scalars")
    assert len(rows) >= 2  # a 3 s session: the first after 1 s, then every second (5 s before: none or one)
    np.testing.assert_allclose([r[0] for r in rows], 500.0, rtol=0.02)
    assert paths.rate("status/sim-allegro").startswith(paths.STATUS_RATES + "/")


def _blueprint(rrd: Path) -> dict[str, dict]:
    """The views of the recording's blueprint: display name -> {class, origin, query, eye, y range}."""
    reader = RrdReader(rrd)
    (store,) = reader.blueprints()
    parts: dict[str, dict] = defaultdict(dict)
    for c in reader.stream(store=store).to_chunks():
        batch = c.to_record_batch()
        batch = batch.select([n for n in batch.schema.names if not n.startswith("log_")])
        for row in batch.to_pylist():
            view = "/".join(c.entity_path.split("/")[:3])
            parts[view].update({k: v for k, v in row.items() if ":" in k})
    return {
        p["ViewBlueprint:display_name"][0]: p
        for v, p in parts.items()
        if v.startswith("/view/") and p.get("ViewBlueprint:display_name")
    }


def test_blueprint_frames_every_hand_and_plans_the_views(session: dict) -> None:
    views = _blueprint(session["rrd"])
    for hand in TARGETS:
        assert views[f"k {hand}"]["ViewBlueprint:space_origin"] == [paths.gains(hand)]
        assert views[f"touching {hand}"]["ViewBlueprint:space_origin"] == [paths.touching(hand)]
        assert views[f"force {hand} [N]"]["ViewBlueprint:space_origin"] == [paths.contact_force(hand)]
    assert views["rates [Hz]"]["ViewContents:query"] == [f"{paths.RATES}/**", f"- {paths.STATUS_RATES}/**"]
    assert views["p50/p90 [µs]"]["ViewBlueprint:space_origin"] == [paths.LATENCY_TYPICAL]
    assert views["p99/max [µs]"]["ViewBlueprint:space_origin"] == [paths.LATENCY_WORST]
    for name in (f"touching {TARGETS[0]}", "rates [Hz]", f"k {TARGETS[0]}"):
        (ranges,) = views[name]["VisibleTimeRanges:ranges"]
        assert ranges["range"]["start"] == -10_000_000_000  # the last 10 s
    spatial = views["hands"]
    eye = np.array(spatial["EyeControls3D:position"][0])
    target = np.array(spatial["EyeControls3D:look_target"][0])
    # Every hand's wrist and fingertips within the eye's field of view (half the vertical one, either way).
    axis = (target - eye) / np.linalg.norm(target - eye)
    for i, kin in enumerate(session["hands"].values()):
        points = np.vstack([kin.tip_positions(kin.neutral()), np.zeros((1, 3))]) + np.array([i * 0.25, 0.0, 0.0])
        for p in points:
            ray = (p - eye) / np.linalg.norm(p - eye)
            assert np.degrees(np.arccos(np.clip(ray @ axis, -1, 1))) < np.degrees(VIEW_FOV_Y) / 2, kin.name


def _panel_states(rrd: Path) -> dict[str, int]:
    """The recording blueprint's panels: entity path -> state (1 hidden, 2 collapsed, 3 expanded)."""
    reader = RrdReader(rrd)
    (store,) = reader.blueprints()
    states = {}
    for c in reader.stream(store=store).to_chunks():
        batch = c.to_record_batch()
        for name in batch.schema.names:
            if name.endswith("Blueprint:state"):
                states[c.entity_path] = batch.column(name).to_pylist()[-1][0]
    return states


def test_blueprint_closes_the_side_panels_so_the_views_get_the_window(session: dict) -> None:
    states = _panel_states(session["rrd"])
    assert states["/blueprint_panel"] == 2 and states["/selection_panel"] == 2  # collapsed
    assert states["/time_panel"] == 2  # the compact time bar: the cursor stays in reach


def test_plots_run_on_session_seconds_from_the_first_message(session: dict) -> None:
    assert session["viewer"].session_start_ns == T0  # the first frame's stamp
    for path in (paths.gains(TARGETS[0]), paths.contact_force(TARGETS[0]), paths.tip_targets(TARGETS[0])):
        for chunk in (c for c in session["chunks"][path] if not c.is_static):
            batch = chunk.to_record_batch()
            wall = batch.column(paths.TIMELINE).cast("int64").to_numpy()
            since = batch.column(paths.SESSION_TIMELINE).cast("int64").to_numpy()
            np.testing.assert_array_equal(since, wall - T0)
    views = _blueprint(session["rrd"])
    for name in (f"touching {TARGETS[0]}", "rates [Hz]", f"k {TARGETS[0]}"):
        (ranges,) = views[name]["VisibleTimeRanges:ranges"]
        assert ranges["timeline"] == paths.SESSION_TIMELINE


def test_titles_are_short_and_legends_sit_above_the_zero_one_lines(session: dict) -> None:
    views = _blueprint(session["rrd"])
    plots = {name: v for name, v in views.items() if name != "hands"}
    # A plot a fifth of a window wide shows its whole title: a dozen characters besides the hand's name.
    assert plots and max(len(name) - sum(len(h) for h in TARGETS if h in name) for name in plots) <= 12
    for hand in TARGETS:
        for name, top in ((f"k {hand}", 1.0), (f"touching {hand}", len(session["hands"][hand].fingers) - 0.3)):
            legend = views[name]
            assert legend["PlotLegend:corner"] == [2]  # right top: in the headroom above the lines
            (low, high) = legend["ScalarAxis:range"][0]
            assert high - top >= 0.35 * (high - low)  # a legend of five fingers in a plot a third of a window high


@pytest.mark.parametrize("hand", TARGETS)
def test_touching_shows_the_tips_that_touch_even_without_object_force(session: dict, hand: str) -> None:
    fingers = session["hands"][hand].fingers
    chunks = session["chunks"][paths.touching(hand)]
    assert _series_names(chunks) == [f"{hand} {f}" for f in fingers]
    rows = np.array(_rows(chunks, "scalars"))
    assert len(rows) == FRAMES  # every state, like the force
    lanes = np.arange(len(fingers), dtype=float)
    # The thumb and index touch (the rod and each other) in every state, the others nothing: a step up in their lane.
    np.testing.assert_allclose(rows, np.tile(lanes + 0.7 * (lanes < 2), (FRAMES, 1)))


def _luminance(rgb: tuple[int, ...]) -> float:
    """WCAG relative luminance of an sRGB colour."""
    c = np.asarray(rgb[:3], dtype=float) / 255
    c = np.where(c <= 0.03928, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return float(c @ [0.2126, 0.7152, 0.0722])


def test_the_human_hand_stands_out_from_the_background_and_the_robot_hands(session: dict) -> None:
    views = _blueprint(session["rrd"])
    packed = views["hands"]["Background:color"][0]
    background = ((packed >> 24) & 255, (packed >> 16) & 255, (packed >> 8) & 255)
    assert background == SCENE_BACKGROUND
    contrast = (_luminance(PRIMARY_COLOR) + 0.05) / (_luminance(background) + 0.05)
    assert contrast >= 4.5  # WCAG's contrast for text: a hand's outline reads at a glance
    nearest = min(np.linalg.norm(np.subtract(PRIMARY_COLOR, c)) for c in TARGET_COLORS)
    assert nearest >= 70  # [0–255 RGB distance] not mistaken for a robot hand


def test_a_hand_with_a_forearm_is_framed_on_its_fingers_and_labelled_beyond_them(tmp_path: Path) -> None:
    from shared.models.hands.propose import propose, write_folder

    urdf = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_right.urdf"
    shadow = load_hand(write_folder(propose(urdf), tmp_path / "shadow"))
    rec = rr.RecordingStream("handmap_test_framing")
    rec.save(tmp_path / "framing.rrd")
    viewer = HandViewer([load_hand("paradigmatic"), shadow], rec)
    model = viewer._hands[shadow.name].model
    box = model.bounds()
    tips = shadow.tip_positions(shadow.neutral())
    # The forearm's link frame is 0.25 m behind the palm: the box ends a margin behind the palm's centre.
    assert box.lower[1] == pytest.approx(-0.02, abs=0.015)
    assert box.upper[1] >= tips[:, 1].max() + 0.02  # the fingertips and the label beyond them
    assert model.label_position[1] > tips[:, 1].max()  # where no forearm covers it
    viewer.close()
