"""Every bad hand input gives its own error, naming what is wrong."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from shared.core.errors import HandConfigError, HandFileError, JointVectorError, UnknownHandError, UrdfError
from shared.models.hands import builtin_hands_dir, load_hand


@pytest.fixture
def hand_copy(tmp_path: Path) -> Path:
    dst = tmp_path / "my_hand"
    shutil.copytree(builtin_hands_dir() / "allegro", dst)
    return dst


def edit(path: Path, old: str, new: str) -> None:
    """Replace every occurrence of `old` (a name is renamed wherever the file uses it)."""
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new))


def test_unknown_hand_name_lists_the_known_ones() -> None:
    with pytest.raises(UnknownHandError, match=r"unknown hand 'no_such_hand'.*allegro"):
        load_hand("no_such_hand")


def test_copied_folder_loads_by_path(hand_copy: Path) -> None:
    assert load_hand(hand_copy).nq == 16


def test_missing_urdf(hand_copy: Path) -> None:
    (hand_copy / "hand.urdf").unlink()
    with pytest.raises(HandFileError, match="URDF not found"):
        load_hand(hand_copy)


def test_missing_config(tmp_path: Path) -> None:
    with pytest.raises(UnknownHandError):
        load_hand(tmp_path / "empty")


def test_urdf_that_does_not_parse(hand_copy: Path) -> None:
    urdf = hand_copy / "hand.urdf"
    urdf.write_text(urdf.read_text()[:-200])
    with pytest.raises(UrdfError, match="not well-formed XML"):
        load_hand(hand_copy)


def test_urdf_joint_without_limits(hand_copy: Path) -> None:
    edit(hand_copy / "hand.urdf", '<limit lower="-0.594713"', '<nolimit lower="-0.594713"')
    with pytest.raises(UrdfError, match="needs a <limit>"):
        load_hand(hand_copy)


def test_config_names_a_joint_the_urdf_lacks(hand_copy: Path) -> None:
    edit(hand_copy / "hand.toml", "index_pip", "index_knuckle")
    with pytest.raises(HandConfigError, match="'index_knuckle' is not a revolute joint"):
        load_hand(hand_copy)


def test_config_names_a_frame_the_urdf_lacks(hand_copy: Path) -> None:
    edit(hand_copy / "hand.toml", 'tip = "ring_tip"', 'tip = "ring_nail"')
    with pytest.raises(HandConfigError, match="'ring_nail', not a link"):
        load_hand(hand_copy)


def test_config_that_is_not_toml(hand_copy: Path) -> None:
    (hand_copy / "hand.toml").write_text("name = \n")
    with pytest.raises(HandConfigError, match="not valid TOML"):
        load_hand(hand_copy)


def test_config_with_skewed_frame(hand_copy: Path) -> None:
    edit(hand_copy / "hand.toml", "y_axis = [0, 1, 0]", "y_axis = [0.5, 1, 0]")
    with pytest.raises(HandConfigError, match="perpendicular"):
        load_hand(hand_copy)


def test_config_coupling_must_match_mimic(hand_copy: Path) -> None:
    with (hand_copy / "hand.toml").open("a") as f:
        f.write('\n[coupled]\nindex_dip = { driver = "index_pip" }\n')
    with pytest.raises(HandConfigError):
        load_hand(hand_copy)


def test_wrong_length_and_non_finite_joint_vectors() -> None:
    hand = load_hand("allegro")
    with pytest.raises(JointVectorError, match=r"shape \(15,\), expected \(16,\)"):
        hand.check(np.zeros(15))
    q = np.zeros(16)
    q[5] = np.nan
    with pytest.raises(JointVectorError, match=r"non-finite value for joint.*index_mcp"):
        hand.check(q)
