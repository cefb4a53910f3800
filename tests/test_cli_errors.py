"""Bad arguments and bad files given to the CLI: a non-zero exit and one line naming the problem, never a
traceback."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from shared.models.hands.propose import propose, write_folder
from tests.support import handmap

pytestmark = pytest.mark.graph  # the CLI as a subprocess

EXAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "example" / "session.mcap"
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    tmp = tmp_path_factory.mktemp("bad")
    truncated, garbage, empty = tmp / "truncated.mcap", tmp / "garbage.mcap", tmp / "empty"
    truncated.write_bytes(EXAMPLE.read_bytes()[:5000])
    garbage.write_text("not an mcap\n")
    empty.mkdir()
    broken_hand = tmp / "broken_hand"
    shutil.copytree(Path(__file__).resolve().parents[1] / "hands" / "allegro", broken_hand)
    (broken_hand / "hand.urdf").write_text("<robot name='x'><link name='a'>")  # cut off
    left_hand = write_folder(propose(DATA / "hands" / "shadow_hand" / "shadow_hand_left.urdf"), tmp / "shadow_left")
    random_npz = tmp / "random.npz"
    random_npz.write_bytes(bytes(range(256)) * 8)
    all_nan = tmp / "all_nan.npy"
    np.save(all_nan, np.full((30, 21, 3), np.nan))
    return {
        "all_nan": str(all_nan),
        "right_hand": str(DATA / "human" / "keypoints_mediapipe.npz"),  # (one unnamed hand: the right's)
        "hand_model": str(Path(__file__).resolve().parent / "data" / "human" / "hand_landmarker.task"),
        "random_npz": str(random_npz),
        "truncated": str(truncated),
        "garbage": str(garbage),
        "empty": str(empty),
        "broken_hand": str(broken_hand),
        "left_hand": str(left_hand),
        "out": str(tmp / "out.mcap"),
    }


CASES = {
    "replay a missing file": (["replay", "{tmp}/none.mcap"], "none.mcap"),
    "verify a truncated recording": (["replay", "{truncated}", "--verify"], "truncated.mcap"),
    "verify what is not an MCAP": (["replay", "{garbage}", "--verify"], "not an MCAP file"),
    "run on random bytes named .npz": (["run", "--input", "{random_npz}"], "not a .npz archive"),
    # Dead inputs fail before any service starts: a camera OpenCV cannot open (this machine has none), a file
    # whose every frame the source would reject.
    "run a camera that does not open": (
        ["run", "--input", "camera:7", "--hand-model", "{hand_model}"],
        "--input camera:7: OpenCV cannot open it",
    ),
    "run an all-NaN keypoint file": (
        ["run", "--input", "{all_nan}", "--input-rate", "30"],
        "no usable frame: of its 30 frames, 30 nonfinite",
    ),
    "run a hand folder that does not exist": (["run", "--hand", "./no/such/hand"], "'./no/such/hand' does not exist"),
    "run a folder without hand.toml": (["run", "--hand", "{empty}"], "holds no hand.toml"),
    "show a folder without a session": (["sessions", "show", "{empty}"], "no session.mcap"),
    "recover a missing file": (["recover", "{tmp}/none.mcap", "{out}"], "none.mcap"),
    "run an unknown hand": (["run", "--hand", "nosuch", "--seconds", "1"], "unknown hand 'nosuch'"),
    "run an unknown mode": (["run", "--mode", "sideways"], "--mode 'sideways'"),
    "run an unknown scenario": (["run", "--scenario", "juggle"], "--scenario 'juggle'"),
    "bench an unknown hand": (["bench", "mapper", "--hand", "nosuch"], "unknown hand 'nosuch'"),
    "bring up an unknown hand": (["up", "--hand", "nosuch"], "nosuch"),
    "run a left hand from a right hand's keypoints without --mirror": (
        ["run", "--input", "{right_hand}", "--hand", "{left_hand}", "--seconds", "1"],
        "shadow_left is a left hand, and the input gives only the person's right hand",
    ),
    "bring up a left hand from a right hand's keypoints without --mirror": (
        ["up", "--input", "{right_hand}", "--hand", "left={left_hand}"],
        "Give --mirror to run it so",
    ),
    "run a scenario per side that is none": (["run", "--scenario", "left=juggle"], "'juggle' (left) is not one of"),
    "run a right hand as a left one": (["run", "--hand", "left=allegro"], "allegro is a right hand"),
    "run a left hand as a right one": (["run", "--hand", "right={left_hand}", "--mirror"], "is a left hand"),
    "run a hand with a side that is none": (["run", "--hand", "up=allegro"], "'up' is not a side"),
    "calibrate pinches without an input": (["run", "--pinch-calibration", "{garbage}"], "--pinch-calibration needs"),
    "calibrate pinches from what is not keypoints": (
        ["run", "--input", "zenoh", "--pinch-calibration", "{garbage}"],
        "garbage.mcap",
    ),
    "show a broken URDF": (["hands", "show", "{broken_hand}"], "hand.urdf"),
    "map to a broken URDF": (["bench", "mapper", "--hand", "{broken_hand}", "--frames", "10"], "hand.urdf"),
    "log views to an impossible file": (
        ["metrics", "--connect", "tcp/127.0.0.1:1", "--save", "/proc/none/x.rrd", "--out", "{tmp}/m"],
        "cannot open the Rerun views",
    ),
}


@pytest.mark.parametrize("case", list(CASES))
def test_bad_arguments_exit_non_zero_with_a_message(case: str, files: dict[str, str]) -> None:
    args, expected = CASES[case]
    if "camera" in case:
        pytest.importorskip("mediapipe")  # (without it, the error is the extra to install)
    tmp = str(Path(files["empty"]).parent)
    run = handmap(*(a.format(tmp=tmp, **files) for a in args), timeout=120)
    assert run.returncode != 0, run.stdout
    assert "Traceback" not in run.stderr, run.stderr
    assert expected in run.stderr, run.stderr
    assert "recover" not in run.stderr or "recover" in case or "truncated" in case, run.stderr
    assert "allow_pickle" not in run.stderr, run.stderr


def test_a_silent_zenoh_input_says_where_to_publish_and_exits_non_zero(tmp_path: Path) -> None:
    """`--input zenoh` with nothing publishing: the key and the router endpoint an outside tracker must use are
    printed, the silence is reported every 5 s, and the run that got no frame exits 1 saying why."""
    run = handmap("run", "--input", "zenoh", "--seconds", "8", "--out", str(tmp_path / "s"), timeout=240)
    assert run.returncode == 1, run.stderr
    assert "publish HandKeypoints on handmap/run/ph/keypoints through the router at tcp/127.0.0.1:" in run.stderr
    assert "no HandKeypoints on handmap/run/ph/keypoints for 5 s" in run.stderr, run.stderr
    assert "no usable frame: no HandKeypoints came on handmap/run/ph/keypoints" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr, run.stderr
