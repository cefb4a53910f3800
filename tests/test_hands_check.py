"""`hands check` catches each failure class: fixtures made by breaking a good folder (allegro) in tmp_path."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from shared.apps.hand_contract import FAIL, PASS, WARN, check_folder
from shared.models.hands import builtin_hands_dir


@pytest.fixture
def good(tmp_path: Path) -> Path:
    folder = tmp_path / "allegro"
    shutil.copytree(builtin_hands_dir() / "allegro", folder)
    return folder


def _edit(path: Path, old: str, new: str, count: int = 1) -> None:
    text = path.read_text()
    assert old in text, old
    path.write_text(text.replace(old, new, count))


def _zero_effort(f: Path) -> None:
    _edit(f / "hand.urdf", 'effort="', 'effort="0" x="')


def _no_inertial(f: Path) -> None:
    text = (f / "hand.urdf").read_text()
    start = text.index("<inertial>", text.index('<link name="index_link1"'))
    end = text.index("</inertial>", start) + len("</inertial>")
    (f / "hand.urdf").write_text(text[:start] + text[end:])


def _bare_tip(f: Path) -> None:
    text = (f / "hand.urdf").read_text()
    start = text.index("<collision>", text.index('<link name="index_tip"'))
    end = text.index("</collision>", start) + len("</collision>")
    (f / "hand.urdf").write_text(text[:start] + text[end:])


def _missing_mesh(f: Path) -> None:
    _edit(
        f / "hand.urdf",
        "</robot>",
        '<link name="extra"><visual><geometry><mesh filename="gone.obj"/></geometry>'
        '</visual></link><joint name="extra_fixed" type="fixed"><parent link="palm"/><child link="extra"/></joint>'
        "</robot>",
    )


def _bad_toml(f: Path) -> None:
    _edit(f / "hand.toml", "[frame]", "[frame\n")


def _unknown_source(f: Path) -> None:
    _edit(f / "hand.toml", 'index_mcp = "index_mcp"', 'index_mcp = "index_knuckle"')


def _reversed_entry(f: Path) -> None:
    _edit(f / "hand.toml", 'index_mcp = "index_mcp"', 'index_mcp = { from = "index_mcp", scale = -1.0 }')


def _reversed_abduction(f: Path) -> None:
    _edit(f / "hand.toml", 'index_abd = "index_abd"', 'index_abd = { from = "index_abd", scale = -1.0 }')


def _closing_index(f: Path) -> None:
    """The index's flexion entries turned as a left hand's were when proposed in the right-hand frame."""
    for joint in ("index_mcp", "index_pip", "index_dip"):
        _edit(f / "hand.toml", f'{joint} = "{joint}"', f'{joint} = {{ from = "{joint}", scale = -1.0, offset = 1.4 }}')


def _turned_tip(f: Path) -> None:
    _edit(f / "hand.toml", 'tip = "index_tip"', 'tip = "index_tip"\ntip_rpy = [0, 0, 3.14159]')


def _flipped_frame(f: Path) -> None:
    _edit(f / "hand.toml", "x_axis = [-1, 0, 0]", "x_axis = [1, 0, 0]")


BROKEN: dict[str, tuple[Callable[[Path], None], str, str]] = {
    "zero effort": (_zero_effort, "limits", FAIL),
    "no inertial": (_no_inertial, "inertials", WARN),
    "bare tip": (_bare_tip, "tip_collision", WARN),
    "missing mesh": (_missing_mesh, "meshes", FAIL),
    "bad toml": (_bad_toml, "config", FAIL),
    "unknown primary joint": (_unknown_source, "joint_map", FAIL),
    "reversed flexion entry": (_reversed_entry, "joint_map", FAIL),
    "reversed abduction entry": (_reversed_abduction, "joint_map", WARN),
    "turned tip": (_turned_tip, "tip_axes", WARN),
    "flipped frame": (_flipped_frame, "hand_frame", WARN),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_check_catches(good: Path, case: str) -> None:
    breaks, item, status = BROKEN[case]
    breaks(good)
    report = check_folder(good, mapping=False)
    assert report.item(item).status == status, report.item(item)
    assert report.status == (FAIL if status == FAIL else report.status)


def test_good_folder_passes_with_the_mapping_items(good: Path) -> None:
    report = check_folder(good)
    assert report.status != FAIL
    for name in ("simulator", "limits", "inertials", "tip_collision", "tip_axes", "hand_frame", "reach"):
        assert report.item(name).status == PASS, report.item(name)
    tip = report.item("tip_to_tip")
    assert tip.status == PASS and set(tip.data["gap_mm"]) == {"index", "middle", "ring"}
    assert min(tip.data["joint_phase_follows"].values()) > 0.9, tip.data  # each finger opens with the primary's


def test_tip_to_tip_fails_a_finger_that_closes_while_the_primarys_opens(good: Path) -> None:
    """The Cartesian phase hides an inverted joint map at the contact (the gap stays small): the joint phase
    (k = 0 frames) shows it, the index opening while the primary's closes."""
    _closing_index(good)
    report = check_folder(good)
    joint_map, tip = report.item("joint_map"), report.item("tip_to_tip")
    assert joint_map.status == FAIL and set(joint_map.data["closing_against"]) >= {"index_mcp", "index_pip"}
    assert "closes while the human's opens" in joint_map.detail
    assert tip.status == FAIL, tip
    follows = tip.data["joint_phase_follows"]
    assert follows["index"] < 0 < min(follows["middle"], follows["ring"]), follows


def test_check_reports_the_collision_model_and_warns_of_pairs_touching_at_the_zero_pose(good: Path) -> None:
    item = check_folder(good, mapping=False).item("collision_model")
    # allegro's thumb base sits in its palm box: the pairs are left out, with a warning naming them
    assert item.status == WARN and "palm–thumb_link2" in item.detail, item
    data = item.data
    assert data is not None and data["pairs"] > 0 and data["outside_mm_max"] == 0.0
    shapes = [shape for link in data["links"].values() for shape in link]
    assert len(shapes) == data["shapes"] and {s["primitive"] for s in shapes} == {"capsule", "box"}
    assert all(s["volume_ratio"] >= 1.0 for s in shapes)  # each contains its URDF shape
