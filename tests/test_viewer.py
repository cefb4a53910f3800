"""The Rerun viewer: a synthetic session written to an .rrd, read back with Rerun's own reader.

Checks what a reader of the file sees: the hands' URDF geometry and transforms, poses decimated to the viewer
rate, every scalar row with its message timestamp, and that the recorded transform chain puts each fingertip
where Pinocchio does.
"""

from __future__ import annotations

import argparse
import shutil
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from shared.apps.viewer import HandViewer, add_sink_arguments, paths, start_recording
from shared.core.errors import JointVectorError, ParameterError
from shared.models.hands import HandKinematics, load_hand

T0_NS = 1_760_000_000_000_000_000  # a wall-clock time [ns]
SECONDS = 3
RATE_HZ = 1000
SPACING = 0.25  # [m]
STAGES = ("source_to_mapper", "mapper_compute", "mapper_to_sim", "end_to_end")


@pytest.fixture(scope="module")
def hands() -> list[HandKinematics]:
    return [load_hand("paradigmatic"), load_hand("allegro")]


def _poses(kin: HandKinematics, n: int) -> np.ndarray:
    """(n, nq) a smooth sweep through the joint range [rad]."""
    s = 0.5 + 0.4 * np.sin(np.linspace(0, 2 * np.pi, n))[:, None]
    return kin.lower + s * (kin.upper - kin.lower)


@pytest.fixture(scope="module")
def session(hands: list[HandKinematics], tmp_path_factory: pytest.TempPathFactory) -> dict:
    """3 s of 1 kHz data for paradigmatic + allegro, through the default sink (no flag: save to the default path)."""
    rrd = tmp_path_factory.mktemp("viewer") / "out" / "session.rrd"
    parser = argparse.ArgumentParser()
    add_sink_arguments(parser)
    rec = start_recording(parser.parse_args([]), "handmap_test", rrd)
    primary, allegro = hands
    viewer = HandViewer(hands, rec, spacing=SPACING)
    n = SECONDS * RATE_HZ
    times = T0_NS + np.arange(n, dtype=np.int64) * (1_000_000_000 // RATE_HZ)
    q_ph, q_al = _poses(primary, n), _poses(allegro, n)
    logged = {"paradigmatic": [], "allegro": []}
    for i, t in enumerate(times.tolist()):
        if viewer.log_primary(t, q_ph[i]):
            logged["paradigmatic"].append(i)
        if viewer.log_target("allegro", t, q_al[i]):
            logged["allegro"].append(i)
        viewer.log_targets("allegro", t, allegro.tip_positions(q_al[i]))
        viewer.log_gains("allegro", t, np.full(len(allegro.fingers), i / n))
        viewer.log_latencies(t, {stage: 100.0 + i for stage in STAGES})
        viewer.log_rate("ph", t, 1000.0)
    viewer.close()
    stats = viewer.stats
    viewer.close()  # idempotent
    return {
        "path": rrd,
        "viewer": viewer,
        "stats": stats,
        "times": times,
        "q": {"paradigmatic": q_ph, "allegro": q_al},
        "logged": logged,
    }


def _chunks(path: Path) -> dict[str, list]:
    by_entity = defaultdict(list)
    for chunk in RrdReader(path).stream().to_chunks():
        by_entity[chunk.entity_path].append(chunk)
    return by_entity


def _temporal_rows(chunks: list) -> tuple[int, np.ndarray]:
    """Number of rows on the `time` timeline and their timestamps [ns], sorted."""
    stamps = []
    for c in chunks:
        if not c.is_static:
            batch = c.to_record_batch()
            stamps.append(batch.column(paths.TIMELINE).cast("int64").to_numpy())
    t = np.sort(np.concatenate(stamps)) if stamps else np.array([], dtype=np.int64)
    return len(t), t


def _scalar_count(chunks: list) -> int:
    """Scalar values in the temporal chunks of an entity (several series per row where an entity has several)."""
    total = 0
    for c in chunks:
        if not c.is_static:
            batch = c.to_record_batch()
            column = next(name for name in batch.schema.names if name.lower().endswith("scalars"))
            total += len(batch.column(column).flatten())
    return total


def test_file_is_complete_and_lists_the_expected_entities(session: dict, hands: list[HandKinematics]) -> None:
    reader = RrdReader(session["path"])
    assert len(reader.recordings()) == 1
    assert reader.blueprints(), "the viewer sends the default blueprint planned for its hands"
    entities = set(reader.store().schema().entity_paths())
    for kin in hands:
        name = kin.name
        for path in (paths.hand_joints(name), paths.hand_tf_static(name), paths.hand_placement(name)):
            assert path in entities
        geometry = [e for e in entities if e.startswith(paths.hand_geometry(name) + "/")]
        links_with_geometry = {e.split("/")[-2] for e in geometry}
        assert links_with_geometry, f"{name}: no URDF geometry in the recording"
        assert kin.urdf.root_link in links_with_geometry
        for finger in kin.config.fingers:
            assert finger.tip in links_with_geometry, f"{name}: fingertip link {finger.tip} has no geometry"
    assert paths.tip_targets("allegro") in entities
    assert paths.gains("allegro") in entities
    assert paths.latencies(STAGES) in entities
    assert paths.rate("ph") in entities


def test_visuals_are_decimated_and_scalars_all_there(session: dict, hands: list[HandKinematics]) -> None:
    chunks = _chunks(session["path"])
    n = SECONDS * RATE_HZ
    expected_updates = SECONDS * 30
    for kin in hands:
        rows, stamps = _temporal_rows(chunks[paths.hand_joints(kin.name)])
        n_joints = len(kin.full_joint_names)
        assert rows % n_joints == 0
        updates = np.unique(stamps)
        assert len(updates) == rows // n_joints == len(session["logged"][kin.name])
        assert 0.95 * expected_updates <= len(updates) <= expected_updates + 1
        assert np.diff(updates).min() >= 1e9 / 30 - 1  # nothing closer than the viewer period
        np.testing.assert_array_equal(updates, session["times"][session["logged"][kin.name]])
    rows, _ = _temporal_rows(chunks[paths.tip_targets("allegro")])
    assert 0.95 * expected_updates <= rows <= expected_updates + 1

    widths = {paths.gains("allegro"): len(hands[1].fingers), paths.latencies(STAGES): len(STAGES), paths.rate("ph"): 1}
    for path, width in widths.items():
        rows, stamps = _temporal_rows(chunks[path])
        assert rows == n, path
        np.testing.assert_array_equal(stamps, session["times"])  # message time, not arrival time
        assert _scalar_count(chunks[path]) == n * width, path
    stats = session["stats"]
    percentile_rows, _ = _temporal_rows(chunks[paths.latency_typical()])
    assert percentile_rows == _temporal_rows(chunks[paths.latency_worst()])[0]
    assert percentile_rows == SECONDS * 2 - 1  # a row of p50 / p90 and one of p99 / max per full 0.5 s of messages
    assert stats.scalar_rows == n * (len(hands[1].fingers) + len(STAGES) + 1) + 4 * percentile_rows
    assert stats.scalar_rows_pending == 0
    assert stats.visuals_logged + stats.visuals_decimated == 3 * n


def _matrix(translation, quaternion=None, mat3x3=None) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = translation
    if quaternion is not None:
        x, y, z, w = quaternion
        t[:3, :3] = [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    if mat3x3 is not None:
        t[:3, :3] = np.asarray(mat3x3, dtype=float).reshape(3, 3).T  # Rerun stores 3x3 matrices column-major
    return t


def _edges(chunks: list, at_ns: int | None) -> dict[str, tuple[str, np.ndarray]]:
    """child frame -> (parent frame, parent_from_child) from the Transform3D rows of `chunks` (at one time)."""
    out = {}
    for c in chunks:
        batch = c.to_record_batch()
        stamps = batch.column(paths.TIMELINE).cast("int64").to_pylist() if at_ns is not None else None
        for k, row in enumerate(batch.to_pylist()):
            if stamps is not None and stamps[k] != at_ns:
                continue
            quaternion = row.get("Transform3D:quaternion")
            mat3x3 = row.get("Transform3D:mat3x3")
            out[row["Transform3D:child_frame"][0]] = (
                row["Transform3D:parent_frame"][0],
                _matrix(
                    row["Transform3D:translation"][0],
                    quaternion[0] if quaternion else None,
                    mat3x3[0] if mat3x3 else None,
                ),
            )
    return out


@pytest.mark.parametrize("index", [0, 1])
def test_recorded_transforms_put_the_fingertips_where_pinocchio_does(
    session: dict, hands: list[HandKinematics], index: int
) -> None:
    kin = hands[index]
    chunks = _chunks(session["path"])
    i = session["logged"][kin.name][-1]
    t = int(session["times"][i])
    edges = _edges(chunks[paths.hand_tf_static(kin.name)], None)
    edges |= _edges(chunks[paths.hand_placement(kin.name)], None)
    edges |= _edges(chunks[paths.hand_joints(kin.name)], t)  # the pose overrides the URDF's zero pose
    expected = kin.tip_positions(session["q"][kin.name][i]) + [index * SPACING, 0.0, 0.0]  # noqa: RUF005 (numpy broadcast)
    for finger, want in zip(kin.config.fingers, expected):
        frame, world_from_tip = paths.link_frame(kin.name, finger.tip), np.eye(4)
        while frame != paths.WORLD_FRAME:
            frame, parent_from_child = edges[frame]
            world_from_tip = parent_from_child @ world_from_tip
        np.testing.assert_allclose(world_from_tip[:3, 3], want, atol=2e-6, err_msg=f"{kin.name} {finger.name}")


def test_geometry_follows_the_hand_name_not_the_urdf_robot_name(tmp_path: Path) -> None:
    folder = tmp_path / "allegro_copy"
    shutil.copytree(load_hand("allegro").config.folder, folder)
    toml = folder / "hand.toml"
    toml.write_text(toml.read_text().replace('name = "allegro"', 'name = "allegro_copy"', 1))
    import rerun as rr

    rec = rr.RecordingStream("handmap_test_copy")
    rec.save(tmp_path / "copy.rrd")
    viewer = HandViewer([load_hand("allegro"), load_hand(folder)], rec)
    viewer.close()
    entities = RrdReader(tmp_path / "copy.rrd").store().schema().entity_paths()
    for name in ("allegro", "allegro_copy"):
        assert any(e.startswith(paths.hand_geometry(name) + "/box/palm/") for e in entities), name


def test_bad_input_is_reported(hands: list[HandKinematics], tmp_path: Path) -> None:
    import rerun as rr

    rec = rr.RecordingStream("handmap_test_errors")
    rec.save(tmp_path / "errors.rrd")
    viewer = HandViewer(hands, rec)
    with pytest.raises(ParameterError, match=r"unknown|not shown"):
        viewer.log_target("dlr_hit2", T0_NS, np.zeros(3))
    with pytest.raises(JointVectorError, match="shape"):
        viewer.log_target("allegro", T0_NS, np.zeros(3))
    with pytest.raises(ParameterError, match="tip targets"):
        viewer.log_targets("allegro", T0_NS, np.zeros((2, 3)))
    with pytest.raises(ParameterError, match="gains"):
        viewer.log_gains("allegro", T0_NS, [0.5])
    with pytest.raises(ParameterError, match="latency stage"):
        viewer.log_latencies(T0_NS, {"source to mapper": 1.0})
    with pytest.raises(ParameterError, match="distinct"):
        HandViewer([hands[0], hands[0]], rec)
    viewer.close()
    assert viewer.log_primary(T0_NS, hands[0].neutral()) is False
    viewer.log_rate("ph", T0_NS, 1.0)
    assert viewer.stats.calls_after_close == 2


def test_decimation_lets_a_clock_jump_back_through(hands: list[HandKinematics], tmp_path: Path) -> None:
    import rerun as rr

    rec = rr.RecordingStream("handmap_test_jump")
    rec.save(tmp_path / "jump.rrd")
    viewer = HandViewer(hands[:1], rec, visual_rate_hz=10)
    q = hands[0].neutral()
    assert viewer.log_primary(T0_NS, q)
    assert not viewer.log_primary(T0_NS + 50_000_000, q)  # 50 ms < 100 ms
    assert viewer.log_primary(T0_NS + 100_000_000, q)
    assert viewer.log_primary(T0_NS - 10_000_000_000, q)  # a replay restarting
    viewer.close()


@pytest.mark.parametrize(
    ("argv", "expect"),
    [
        ([], {"save": "DEFAULT"}),
        (["--headless"], {"save": "DEFAULT"}),
        (["--save", "X"], {"save": "X"}),
        (["--url", "rerun+http://127.0.0.1:1/proxy"], {"connect": True}),
    ],
)
def test_sink_flags(argv: list[str], expect: dict, monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import rerun as rr

    seen = {}

    def fake_setup(args: argparse.Namespace, application_id: str, **kwargs: object) -> object:
        seen.update(vars(args))
        return rr.RecordingStream(application_id)

    monkeypatch.setattr(rr, "script_setup", fake_setup)
    parser = argparse.ArgumentParser()
    add_sink_arguments(parser)
    for flag in ("--headless", "--connect", "--serve", "--url", "--save", "--stdout"):
        assert any(flag in a.option_strings for a in parser._actions), flag
    args = parser.parse_args([a.replace("X", str(tmp_path / "x.rrd")) for a in argv])
    start_recording(args, "handmap_test_flags", tmp_path / "default.rrd")
    for key, value in expect.items():
        value = {"DEFAULT": str(tmp_path / "default.rrd"), "X": str(tmp_path / "x.rrd")}.get(value, value)
        assert seen[key] == value
    assert vars(args).get("save") in (None, str(tmp_path / "x.rrd"))  # the caller's namespace is left alone
