"""`--hand [SIDE=]HAND` and `--mirror`, in process: the parsing, and the refusals before anything starts (the CLI's
messages as a subprocess shows them: tests/test_cli_errors.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from shared.apps.cli.hand_sides import HandChoice, check_hand_sides, parse_hand_option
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
    assert check_hand_sides(None, mirror=False) == (None, {})  # (up: compose's default hands)
    assert check_hand_sides(["allegro", "right=dlr_hit2"], mirror=False) == (
        ["allegro", "dlr_hit2"],
        {"allegro": "right", "dlr_hit2": "right"},
    )
    assert check_hand_sides(["right=allegro", f"left={left_hand}"], mirror=True) == (
        ["allegro", left_hand],
        {"allegro": "right", "shadow_left": "left"},
    )
    assert check_hand_sides([left_hand], mirror=True)[1] == {"shadow_left": "left"}  # its hand.toml's side
    with pytest.raises(HandmapError, match=r'--hand left=allegro: allegro is a right hand \(.*side = "right"\)'):
        check_hand_sides(["left=allegro"], mirror=True)
    with pytest.raises(HandmapError, match=r"shadow_left is a left hand .*give it as left="):
        check_hand_sides([f"right={left_hand}"], mirror=True)


@pytest.mark.parametrize("given", ["{}", "left={}"])
def test_a_left_target_from_the_right_ph_needs_mirror(left_hand: str, given: str) -> None:
    refused = r"is a left hand, and the session's primary hand is the right one.*--mirror"
    with pytest.raises(HandmapError, match=refused):
        check_hand_sides(["allegro", given.format(left_hand)], mirror=False)
