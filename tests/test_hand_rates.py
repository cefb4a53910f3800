"""A hand mapped below the source's rate (`--hand-rate HAND=HZ`, the mapper's `--max-rate`): which frames it maps,
that mapping a chosen subsequence is exactly mapping that subsequence (so a replay verifies), and the options'
errors. In process, on a fake clock; the graph runs one in tests/test_run.py."""

from __future__ import annotations

import argparse

import numpy as np
import pytest

from services.mapper.service import config_from
from services.sim import add_arguments as add_sim_arguments
from services.sim.service import config_from as sim_config_from
from shared.apps.cli.up_cmd import hand_rate_settings
from shared.core.errors import HandmapError, ParameterError
from shared.core.hand_rates import HAND_RATES_ENV, format_hand_rates, hand_rates_from, parse_hand_rates
from shared.core.pacing import StampRate
from shared.models.hands import load_hand
from shared.models.human.motions import tip_to_tip
from shared.nodes.mapper import MapperConfig, MapperNode
from shared.wire.messages import HandJoints, Stamper

MS = 1_000_000  # [ns]
T0 = 1_800_000_000_000_000_000  # [ns] a wall-clock-like start, so stamps pass the age check


def _frames(n: int, period_ns: int = MS, jitter_ns: int = 0) -> list[HandJoints]:
    """n stamped PH frames of the pinch motion, `period_ns` apart (± a deterministic jitter)."""
    ph = load_hand("paradigmatic")
    motion, stamper = tip_to_tip(ph, ("index",)), Stamper("glove")
    rng = np.random.default_rng(7)
    out = []
    for i in range(n):
        frame = HandJoints(hand=ph.name, positions=motion(0.5 + i * period_ns / 1e9).tolist())
        stamper.stamp(frame, T0 + i * period_ns + int(rng.integers(-jitter_ns, jitter_ns + 1)))
        out.append(frame)
    return out


def test_a_stamp_rate_takes_exactly_its_share_of_jittered_stamps() -> None:
    rate = StampRate(250.0)
    stamps = [f.header.stamp_ns for f in _frames(4000, jitter_ns=300_000)]  # 1 kHz ± 0.3 ms for 4 s
    taken = [s for s in stamps if rate.due(s)]
    assert len(taken) in (1000, 1001)
    gaps = np.diff(taken)
    # each period's first frame at or after its due time: within a frame period plus the jitter after it
    assert gaps.min() > 4 * MS - 1.6 * MS and gaps.max() < 4 * MS + 1.6 * MS


def test_a_stamp_rate_restarts_after_a_pause_and_a_clock_stepped_back() -> None:
    rate = StampRate(100.0)  # 10 ms
    assert [rate.due(T0 + t * MS) for t in (0, 5, 10, 14)] == [True, False, True, False]
    assert rate.due(T0 + 500 * MS)  # a pause: the next frame is taken, the schedule starts there
    assert not rate.due(T0 + 505 * MS)
    assert rate.due(T0 + 100 * MS)  # stepped back: taken, restarted


@pytest.mark.parametrize("rate", [0.0, -5.0, float("nan"), float("inf")])
def test_a_bad_stamp_rate_is_refused(rate: float) -> None:
    with pytest.raises(ValueError):
        StampRate(rate)


def test_a_decimated_hand_maps_the_chosen_frames_exactly_as_a_mapper_given_only_those() -> None:
    """Workspace mapping of a pinch at 1 kHz, mapped at 250 Hz: every 4th frame is mapped, the rest are counted
    as decimated (not superseded), and the commands equal those of a mapper fed only the mapped frames — the warm
    start and the velocity limit's time step are the mapped frames', which is what `replay --verify` assumes."""
    frames = _frames(400)
    limited = MapperNode(MapperConfig("allegro", overrides={"mode": "workspace"}, max_rate_hz=250.0))
    mapped = []
    for frame in frames:
        command = limited.on_frame(frame, frame.header.stamp_ns + 200_000)
        if command is not None:
            mapped.append((frame, list(command.positions)))
    assert len(mapped) == 100 and limited.decimated == 300
    assert limited.check.sequence.gaps == 0 and not limited.rejections.counts
    assert [f.header.seq for f, _ in mapped] == [f.header.seq for f in frames[::4]]
    every = MapperNode(MapperConfig("allegro", overrides={"mode": "workspace"}))
    for frame, positions in mapped:
        assert list(every.on_frame(frame, frame.header.stamp_ns + 200_000).positions) == positions


def test_decimated_frames_keep_the_input_fresh() -> None:
    """At 10 Hz a mapped frame is 100 ms from the next, longer than the 50 ms stale limit: the frames between keep
    the mapper from holding its command as stale."""
    node = MapperNode(MapperConfig("allegro", overrides={"mode": "joint"}, max_rate_hz=10.0))
    for frame in _frames(300):
        node.on_frame(frame, frame.header.stamp_ns)
        assert node.poll(frame.header.stamp_ns + MS) is None
    assert node.stale_holds == 0 and node.decimated == 297


def test_bad_frames_are_rejected_even_when_not_due() -> None:
    node = MapperNode(MapperConfig("allegro", overrides={"mode": "joint"}, max_rate_hz=250.0))
    frames = _frames(3)
    node.on_frame(frames[0], frames[0].header.stamp_ns)
    frames[1].positions[0] = float("nan")
    assert node.on_frame(frames[1], frames[1].header.stamp_ns) is None
    assert node.rejections.counts == {"nonfinite": 1} and node.decimated == 0


def test_hand_rates_read_back_from_the_graph_setting() -> None:
    rates = {"allegro": 1000.0, "dlr_hit2": 250.0, "ubhand4": 333.3}
    assert hand_rates_from({HAND_RATES_ENV: format_hand_rates(rates)}) == rates
    assert hand_rates_from({}) == {} and hand_rates_from({HAND_RATES_ENV: ""}) == {}


@pytest.mark.parametrize(
    ("items", "message"),
    [
        (["dlr_hit2"], "expected HAND=HZ"),
        (["=250"], "expected HAND=HZ"),
        (["dlr_hit2=fast"], "not a number"),
        (["dlr_hit2=0"], "positive"),
        (["dlr_hit2=nan"], "positive"),
        (["dlr_hit2=250", "dlr_hit2=100"], "two rates"),
    ],
)
def test_a_bad_hand_rate_names_what_is_wrong(items: list[str], message: str) -> None:
    with pytest.raises(ParameterError, match=message):
        parse_hand_rates(items, "--hand-rate")


def test_hand_rate_options_are_checked_against_the_hands_and_keyed_by_name() -> None:
    assert hand_rate_settings(["dlr_hit2=250"], ["allegro", "dlr_hit2"]) == {HAND_RATES_ENV: "dlr_hit2=250.0"}
    assert hand_rate_settings([], ["allegro"]) == {}
    with pytest.raises(HandmapError, match="not one of the --hand options"):
        hand_rate_settings(["ubhand4=250"], ["allegro"])
    with pytest.raises(HandmapError):
        hand_rate_settings(["no_such_hand=250"], None)


def _mapper_args(**given) -> argparse.Namespace:
    return argparse.Namespace(**{"param": [], "mode": None, "hand": "allegro", "primary": "paradigmatic",
                                 "stale_after": 50.0, "max_rate": None, "side": None, **given})  # fmt: skip


def test_the_mapper_service_takes_its_hands_rate_from_the_graph_unless_given() -> None:
    env = {HAND_RATES_ENV: "allegro=250.0,dlr_hit2=100.0"}
    assert config_from(_mapper_args(), env).max_rate_hz == 250.0
    assert config_from(_mapper_args(max_rate=500.0), env).max_rate_hz == 500.0
    assert config_from(_mapper_args(hand="ubhand4"), env).max_rate_hz is None
    with pytest.raises(ParameterError, match="--max-rate"):
        config_from(_mapper_args(max_rate=-1.0), env)


def test_the_simulator_ticks_at_its_hands_command_rate_from_the_graph_unless_given() -> None:
    """Its hand's entry in HANDMAP_HAND_RATES, else the source's HANDMAP_RATE, else every physics step."""
    parser = argparse.ArgumentParser()
    add_sim_arguments(parser)

    def steps(env: dict, *argv: str) -> int:
        return sim_config_from(parser.parse_args(["--hand", "allegro", *argv]), env).steps_per_tick

    assert steps({}) == 1
    assert steps({"HANDMAP_RATE": "500"}) == 2
    assert steps({"HANDMAP_RATE": "1000", HAND_RATES_ENV: "allegro=250,dlr_hit2=100"}) == 4
    assert steps({"HANDMAP_RATE": "1000", HAND_RATES_ENV: "dlr_hit2=100"}) == 1
    assert steps({"HANDMAP_RATE": "1000"}, "--command-rate", "200") == 5
    with pytest.raises(ParameterError, match="HANDMAP_RATE 'fast'"):
        steps({"HANDMAP_RATE": "fast"})
    with pytest.raises(ParameterError, match="--command-rate"):
        steps({}, "--command-rate", "0")


def test_without_the_option_the_graphs_setting_is_checked_too(monkeypatch) -> None:
    """A HANDMAP_HAND_RATES set in the shell reaches the services anyway: it is checked and reported like the
    option's."""
    monkeypatch.setenv(HAND_RATES_ENV, "allegro=250")
    assert hand_rate_settings([], ["allegro"]) == {HAND_RATES_ENV: "allegro=250.0"}
    monkeypatch.setenv(HAND_RATES_ENV, "dlr_hit2=250")
    with pytest.raises(HandmapError, match=f"{HAND_RATES_ENV} dlr_hit2=250: dlr_hit2 is not one of"):
        hand_rate_settings([], ["allegro"])


def test_a_decimated_frame_after_a_pause_ends_the_stale_hold() -> None:
    """Frames back after a pause: the first, even one left unmapped by the rate, ends the stale hold."""
    node = MapperNode(MapperConfig("allegro", overrides={"mode": "joint"}, max_rate_hz=10.0))
    frames = _frames(100)
    assert node.on_frame(frames[0], frames[0].header.stamp_ns) is not None
    assert node.poll(frames[0].header.stamp_ns + 60 * MS) is not None and node.stale  # 60 ms without a frame
    back = frames[70]  # 70 ms: before the next due time (100 ms)
    assert node.on_frame(back, back.header.stamp_ns) is None and node.decimated == 1
    assert not node.stale and node.poll(back.header.stamp_ns + MS) is None
