"""A recording carries its hands' folders (hand.toml, URDF, meshes as MCAP attachments), so that a session with a
hand given by path replays and verifies where that folder is not; the recorder and the mapper driven in process."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from shared.apps.verify import verify
from shared.models.hands import load_hand
from shared.models.hands.bundle import hand_files, write_hand_files
from shared.models.hands.propose import propose, write_folder
from shared.nodes.lockstep import LockStep
from shared.nodes.mapper import MapperConfig, MapperNode
from shared.nodes.recorder import RecorderNode
from shared.nodes.source import SourceConfig, SourceNode
from shared.wire.recording.hands import RecordedHands, recorded_hand_files
from shared.wire.transport.keys import Keys

ROOT = Path(__file__).resolve().parents[1]
SHADOW_URDF = ROOT / "tests" / "data" / "hands" / "shadow_hand" / "shadow_hand_right.urdf"


def _my_allegro(folder: Path) -> Path:
    shutil.copytree(ROOT / "hands" / "allegro", folder)
    toml = folder / "hand.toml"
    toml.write_text(toml.read_text().replace('name = "allegro"', 'name = "my_allegro"', 1))
    return folder


def test_a_session_with_a_hand_by_path_verifies_without_the_folder(tmp_path: Path) -> None:
    folder = _my_allegro(tmp_path / "hands" / "my allegro")
    keys = Keys("v")
    session = tmp_path / "session"
    node = RecorderNode(keys, session, 0.05, {}, hands={"my_allegro": str(folder)})
    source = SourceNode(SourceConfig(scenario="tip_to_tip", rate_hz=100.0, once=True))
    mapper = MapperNode(MapperConfig(str(folder), overrides={"mode": "distance"}))
    graph = LockStep({"source": source, "mapper": mapper, "recorder": node}, 100.0)
    for _ in range(120):
        assert len(graph.step()["th/my_allegro/command"]) == 1
    node.close()
    mcap = session / "session.mcap"
    assert set(recorded_hand_files(mcap)) == {"paradigmatic", "my_allegro"}

    shutil.rmtree(folder)  # the machine that verifies has no such folder
    result = verify(mcap)
    assert result["frames"] == 120 and result["mismatches"] == 0 and result["max_abs_diff_rad"] == 0.0


def test_a_recorded_hand_folder_is_the_hand_itself_meshes_included(tmp_path: Path) -> None:
    """The Shadow hand's URDF as downloaded (its collision shapes are meshes): its folder's bundle unpacks to a hand
    with the same kinematics, its meshes beside it."""
    folder = write_folder(propose(SHADOW_URDF), tmp_path / "shadow")
    original = load_hand(folder)
    files = hand_files(original.config)
    assert any(name.endswith(".obj") for name in files), sorted(files)
    unpacked = load_hand(write_hand_files(files, tmp_path / "elsewhere" / "shadow"))
    q = original.neutral() + 0.1
    assert unpacked.joint_names == original.joint_names
    assert np.array_equal(unpacked.tip_positions(q), original.tip_positions(q))


def test_a_recording_without_hand_files_loads_its_hands_by_name(tmp_path: Path) -> None:
    """Recordings made before hands were attached fall back to the hands of those names."""
    hands = RecordedHands(ROOT / "tests" / "data" / "recordings" / "before_hand_files" / "session.mcap")
    assert hands.folder("allegro") is None
    assert hands.load("allegro").name == "allegro"
