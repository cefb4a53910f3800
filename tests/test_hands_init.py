"""`hands init`: a folder proposed from a URDF alone, on the Shadow hand (tests/data/hands/shadow_hand) and on the
built-in hands' URDFs (against their curated hand.toml), and the bad URDFs it must refuse with a clear message."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from shared.apps.hand_contract import FAIL, check_folder
from shared.core.errors import HandFileError, HandmapError, UrdfError
from shared.models.hands import load_hand, load_hand_config
from shared.models.hands.kinematics import HandKinematics
from shared.models.hands.propose import propose, write_folder

DATA = Path(__file__).parent / "data" / "hands"
SHADOW = DATA / "shadow_hand" / "shadow_hand_right.urdf"
SHADOW_LEFT = DATA / "shadow_hand" / "shadow_hand_left.urdf"
BUILTIN = ["paradigmatic", "three_finger", "allegro", "dlr_hit2", "ubhand4"]


def test_shadow_proposal_names_fingers_holds_the_wrist_and_loads(tmp_path: Path) -> None:
    p = propose(SHADOW)
    assert [f.name for f in p.fingers] == ["thumb", "index", "middle", "ring", "little"]
    assert {f.name: f.joints[0] for f in p.fingers} == {
        "thumb": "THJ5",
        "index": "FFJ4",
        "middle": "MFJ4",
        "ring": "RFJ4",
        "little": "LFJ5",
    }
    assert p.fingers[-1].joints == ("LFJ5", "LFJ4", "LFJ3", "LFJ2", "LFJ1")
    assert [f.tip for f in p.fingers] == ["thtip", "fftip", "mftip", "rftip", "lftip"]
    assert p.held == {"WRJ2": 0.0, "WRJ1": 0.0} and p.side == "right"
    folder = write_folder(p, tmp_path / "shadow")
    hand = HandKinematics(load_hand_config(folder))
    assert hand.nq == 22 and len(hand.full_joint_names) == 24
    report = check_folder(folder, mapping=False)
    assert report.status != FAIL, report.summary()
    for name in ("tip_axes", "hand_frame", "joint_map", "simulator"):
        assert report.item(name).status == "PASS", report.item(name)
    collisions = report.item("collision_model")  # meshes fitted with capsules, the palm's with a box or capsule
    assert collisions.status != FAIL and collisions.data is not None and collisions.data["meshes_fitted"] > 0
    assert collisions.data["unread_meshes"] == [] and collisions.data["pairs"] > 0


def test_shadow_left_is_proposed_as_its_right_twin_mirrored(tmp_path: Path) -> None:
    """The left URDF in its own mirrored frame (x towards the little finger, fingers flexing to +z): the same
    fingers, signs and offsets as the right one (FFJ3 = +1 * index_mcp + 0, not -1 * index_mcp + 1.44), its
    tips the right's mirrored (x -> -x), `side = "left"` in hand.toml, and `hands check` content with it."""
    right, left = propose(SHADOW), propose(SHADOW_LEFT)
    assert (right.side, left.side) == ("right", "left")
    assert [(f.name, f.joints, f.tip) for f in left.fingers] == [(f.name, f.joints, f.tip) for f in right.fingers]
    assert [(e.joint, e.source, e.scale, e.offset) for e in left.joint_map] == [
        (e.joint, e.source, e.scale, e.offset) for e in right.joint_map
    ]
    ffj3 = next(e for e in left.joint_map if e.joint == "FFJ3")
    assert (ffj3.source, ffj3.scale, ffj3.offset) == ("index_mcp", 1.0, 0.0)
    folders = {p.side: write_folder(p, tmp_path / p.side) for p in (right, left)}
    assert 'side = "left"' in (folders["left"] / "hand.toml").read_text()
    hands = {side: HandKinematics(load_hand_config(folder)) for side, folder in folders.items()}
    assert hands["left"].config.side == "left" and hands["right"].config.side == "right"
    # The two URDFs come from one CAD model; dex-urdf's left file mirrors the right's kinematics to its 0.1 mm.
    for q in (hands["right"].neutral(), hands["right"].mid_range()):
        np.testing.assert_allclose(
            hands["left"].tip_positions(q), hands["right"].tip_positions(q) * [-1.0, 1.0, 1.0], atol=1e-4
        )
    report = check_folder(folders["left"], mapping=False)
    assert report.status != FAIL, report.summary()
    for name in ("tip_axes", "hand_frame", "joint_map", "simulator"):
        assert report.item(name).status == "PASS", report.item(name)


def test_side_in_hand_toml_is_checked(tmp_path: Path) -> None:
    folder = write_folder(propose(SHADOW), tmp_path / "shadow")
    toml = folder / "hand.toml"
    toml.write_text(toml.read_text().replace('side = "right"', 'side = "up"'))
    with pytest.raises(HandmapError, match=r"side must be one of \('left', 'right'\), got 'up'"):
        load_hand_config(folder)
    toml.write_text(toml.read_text().replace('side = "up"\n', ""))
    assert load_hand_config(folder).side == "right"  # the default


@pytest.mark.parametrize("name", BUILTIN)
def test_builtin_urdf_proposal_against_the_curated_file(name: str) -> None:
    """Fingers and their joints must match; the frame must on every hand with a wrist-to-finger direction (the
    three-finger hand has none); flexion signs must. Abduction and thumb entries are reported, not asserted."""
    curated = load_hand(name).config
    p = propose(curated.urdf)
    assert [(f.name, f.joints) for f in p.fingers] == [(f.name, f.joints) for f in curated.fingers]
    assert p.side == "right" and not p.held
    if name != "three_finger":
        assert p.x_axis @ curated.frame.rotation[:, 0] > 0.98
        assert p.y_axis @ curated.frame.rotation[:, 1] > 0.98
        np.testing.assert_allclose(p.origin, curated.frame.origin, atol=1e-9)
        for e in p.joint_map if curated.role == "target" else ():
            c = curated.joint_map[e.joint]
            if not e.joint.startswith("thumb") and not e.source.endswith("abd"):
                assert (e.source, e.scale) == (c.source, np.sign(c.scale)), e


def test_init_copies_meshes_and_refuses_to_overwrite(tmp_path: Path) -> None:
    p = propose(SHADOW)
    folder = write_folder(p, tmp_path / "x")
    assert (folder / "meshes" / "collision" / "th_middle_E3M5.obj").is_file()
    assert (folder / "hand.urdf").read_text() == SHADOW.read_text()
    with pytest.raises(HandFileError, match=r"already holds a hand\.toml"):
        write_folder(p, folder)


def _urdf(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "bad.urdf"
    path.write_text(f'<robot name="bad">{body}</robot>')
    return path


LINK = '<link name="{0}"/>'
REV = (
    '<joint name="{0}" type="revolute"><parent link="{1}"/><child link="{2}"/><axis xyz="0 0 1"/>'
    '<limit lower="0" upper="1" effort="1" velocity="1"/></joint>'
)


def _bad_no_revolute(tmp_path: Path) -> Path:
    return _urdf(
        tmp_path,
        LINK.format("a") + LINK.format("b") + '<joint name="f" type="fixed"><parent link="a"/>'
        '<child link="b"/></joint>',
    )


def _bad_single_finger(tmp_path: Path) -> Path:
    links = "".join(LINK.format(n) for n in "abc")
    return _urdf(tmp_path, links + REV.format("j1", "a", "b") + REV.format("j2", "b", "c"))


def _bad_loop(tmp_path: Path) -> Path:
    links = "".join(LINK.format(n) for n in "abcd")
    return _urdf(
        tmp_path,
        links
        + REV.format("j1", "a", "b")
        + REV.format("j2", "a", "c")
        + REV.format("j3", "b", "d")
        + REV.format("j4", "c", "d"),
    )


def _bad_missing_mesh(tmp_path: Path) -> Path:
    copy = tmp_path / "shadow"
    shutil.copytree(SHADOW.parent, copy)
    (copy / "meshes" / "collision" / "th_middle_E3M5.obj").unlink()
    return copy / SHADOW.name


def _bad_unreadable(tmp_path: Path) -> Path:
    path = tmp_path / "bad.urdf"
    path.write_bytes(b"\x00\x01 not xml")
    return path


BAD = {
    "no revolute joints": (_bad_no_revolute, UrdfError, "no revolute joints"),
    "single finger": (_bad_single_finger, UrdfError, "single finger"),
    "loop": (_bad_loop, UrdfError, "loop"),
    "missing mesh": (_bad_missing_mesh, HandFileError, "th_middle_E3M5.obj"),
    "unreadable": (_bad_unreadable, UrdfError, "not well-formed"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_urdf_is_a_clear_error_naming_the_file(tmp_path: Path, case: str) -> None:
    make, kind, words = BAD[case]
    path = make(tmp_path)
    with pytest.raises(kind, match=words) as info:
        propose(path)
    assert isinstance(info.value, HandmapError) and str(path) in str(info.value)


def test_missing_urdf_is_a_file_error(tmp_path: Path) -> None:
    with pytest.raises(HandFileError, match="not found"):
        propose(tmp_path / "nothing.urdf")
