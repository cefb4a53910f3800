"""`--hand [SIDE=]HAND` and `--mirror`, in process: the parsing, and the refusals before anything starts (the CLI's
messages as a subprocess shows them: tests/test_cli_errors.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from shared.apps.cli.hand_sides import (
    HandChoice,
    check_hand_sides,
    follow_sides,
    parse_hand_option,
    scenarios_by_side,
    session_sides,
)
from shared.core.errors import HandmapError
from shared.models.hands.propose import propose, write_folder

SHADOW_LEFT = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_left.urdf"


@pytest.fixture(scope="module")
def left_hand(tmp_path_factory: pytest.TempPathFactory) -> str:
    return str(write_folder(propose(SHADOW_LEFT), tmp_path_factory.mktemp("hands") / "shadow_left"))


def test_parse() -> None:
    assert parse_hand_option("allegro") == HandChoice("allegro", None)
    assert parse_hand_option("right=allegro") == HandChoice("allegro", "right")
    assert parse_hand_option("left=./shadow_left") == HandChoice("./shadow_left", "left")
    with pytest.raises(HandmapError, match=r"--hand up=allegro: 'up' is not a side"):
        parse_hand_option("up=allegro")
    with pytest.raises(HandmapError, match=r"--hand left=: no hand after left="):
        parse_hand_option("left=")


def test_a_path_with_an_equals_sign_is_a_path(tmp_path: Path) -> None:
    folder = tmp_path / "left=odd"
    folder.mkdir()
    assert parse_hand_option(str(folder)) == HandChoice(str(folder), None)


def test_sides_follow_hand_toml_and_a_given_side_must_agree(left_hand: str) -> None:
    assert check_hand_sides(None) == (None, {})  # (up: compose's default hands)
    assert check_hand_sides(["allegro", "right=dlr_hit2"]) == (
        ["allegro", "dlr_hit2"],
        {"allegro": "right", "dlr_hit2": "right"},
    )
    assert check_hand_sides(["right=allegro", f"left={left_hand}"]) == (
        ["allegro", left_hand],
        {"allegro": "right", "shadow_left": "left"},
    )
    assert check_hand_sides([left_hand])[1] == {"shadow_left": "left"}  # its hand.toml's side
    with pytest.raises(HandmapError, match=r'--hand left=allegro: allegro is a right hand \(.*side = "right"\)'):
        check_hand_sides(["left=allegro"])
    with pytest.raises(HandmapError, match=r"shadow_left is a left hand .*give it as left="):
        check_hand_sides([f"right={left_hand}"])


def test_each_hand_follows_the_ph_of_its_side() -> None:
    """The glove emulator gives both sides: a left robot hand follows the left PH, a right one the right; the
    session has the sides its hands need (the right alone for compose's default hands)."""
    follows = follow_sides({"allegro": "right", "shadow_left": "left"}, mirror=False)
    assert follows == {"allegro": "right", "shadow_left": "left"}
    assert session_sides(follows) == ("left", "right")
    assert session_sides(follow_sides({"shadow_left": "left"}, mirror=False)) == ("left",)
    assert session_sides({}) == ("right",)


def test_mirror_drives_every_hand_from_one_ph() -> None:
    """`--mirror`: one PH, the right (as before there were two sides), or a keypoint input's only side."""
    own = {"allegro": "right", "shadow_left": "left"}
    assert follow_sides(own, mirror=True) == {"allegro": "right", "shadow_left": "right"}
    assert follow_sides(own, mirror=True, input_sides=("left",)) == {"allegro": "left", "shadow_left": "left"}


@pytest.mark.parametrize(("own", "given"), [({"shadow_left": "left"}, "right"), ({"allegro": "right"}, "left")])
def test_a_hand_of_a_side_the_input_does_not_give_needs_mirror(own: dict, given: str) -> None:
    """A right robot hand is never driven from a left PH (nor a left one from a right PH) unless asked for."""
    ((hand, side),) = own.items()
    refused = rf"{hand} is a {side} hand, and the input gives only the person's {given} hand.*--mirror"
    with pytest.raises(HandmapError, match=refused):
        follow_sides(own, mirror=False, input_sides=(given,))


def test_scenarios_for_both_sides_or_each() -> None:
    assert scenarios_by_side(None) == {"left": "tip_to_tip", "right": "tip_to_tip"}
    assert scenarios_by_side("sphere") == {"left": "sphere", "right": "sphere"}
    assert scenarios_by_side("right=tip_to_tip,left=open_close") == {"left": "open_close", "right": "tip_to_tip"}
    assert scenarios_by_side("left=open_close") == {"left": "open_close", "right": "tip_to_tip"}
    with pytest.raises(HandmapError, match=r"'juggle' \(right\) is not one of"):
        scenarios_by_side("right=juggle")
    with pytest.raises(HandmapError, match=r"the left side is given twice"):
        scenarios_by_side("left=sphere,left=cylinder")
    with pytest.raises(HandmapError, match=r"'middle=sphere': expected NAME or SIDE=NAME"):
        scenarios_by_side("middle=sphere")


def test_the_sides_an_input_gives(tmp_path: Path) -> None:
    """The emulator, a video, a camera and zenoh give both hands; a file its named sides (one unnamed hand: the
    right, or `--input-side`); a file per side its sides; a glove's joints on ROS 2 the right PH."""
    import numpy as np

    from shared.apps.cli.input_options import input_sides
    from shared.models.human.input_sources import InputSpec, parse_input

    one, both, lefty = tmp_path / "one.npz", tmp_path / "both.npz", tmp_path / "lefty.npz"
    hand = np.zeros((3, 21, 3))
    np.savez(one, keypoints=hand, fps=30.0)
    np.savez(both, keypoints=np.stack([hand, hand], axis=1), sides=["right", "left"], fps=30.0)
    np.savez(lefty, keypoints=hand[:, None], sides=["left"], fps=30.0)
    assert input_sides(None, None) == input_sides(parse_input("zenoh"), None) == ("left", "right")
    assert input_sides(parse_input("camera:0"), None) == ("left", "right")
    assert input_sides(parse_input(str(one)), None) == ("right",)
    assert input_sides(parse_input(str(one)), "left") == ("left",)
    assert input_sides(parse_input(str(both)), None) == ("left", "right")
    assert input_sides(parse_input(str(lefty)), None) == ("left",)
    assert input_sides(parse_input(f"right={one};left={one}"), None) == ("left", "right")
    assert input_sides(InputSpec("ros2", "/glove"), None) == ("right",)
