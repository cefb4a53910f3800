"""The glove emulator's logic: a primary-hand motion sampled once a tick, per side (a person's right hand on
ph/joints, the left on ph/left/joints, each its own scenario), stopped finger by finger by grasp feedback from the
hands that follow that side, started and stopped by control messages; and the primary hand's TF tree for viewers
(`PHTransforms`), at most 50 times a second whatever the frame rate."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from shared.core.errors import HandmapError, MessageError, ParameterError
from shared.core.pacing import StampRate
from shared.core.sides import check_side, per_side
from shared.models.hands import HandConfig, HandKinematics, load_hand
from shared.models.hands.kinematics import LinkPoses
from shared.models.hands.registry import primary_for_side
from shared.models.human.motions import MOTIONS, Motion, make_motion, return_s, times_played, way_back
from shared.nodes.base import Envelope, Rejections
from shared.nodes.figures.contacts import object_touches
from shared.nodes.grasp import GRASP_RULES, GraspHold
from shared.wire.messages import Control, HandJoints, HandState
from shared.wire.messages.transforms import TF_RATE_HZ, HandTransforms
from shared.wire.transport.keys import CONTROL, ph, stream_matches

MAX_RATE_HZ = 2000.0
DEFAULT_SCENARIO = "tip_to_tip"
PH_FRAME = "ph"  # the primary hand's TF frames: ph/<link> under ph, as a target hand's are <hand>/<link> under <hand>


def ph_frame(side: str) -> str:
    """The TF frame prefix of one side's PH: `ph` for the right (as before there were two), `ph_left`."""
    return PH_FRAME if check_side(side) == "right" else f"{PH_FRAME}_{side}"


@dataclass(frozen=True)
class SourceConfig:
    """hand: the primary hand (of either side: the other side's is its mirror twin, `primary_for_side`);
    scenario: the motion of every side, or each side's (`right=tip_to_tip,left=open_close`, `per_side`; a side not
    named plays tip_to_tip); sides: the PHs to drive, each a frame per tick on its own key (`ph(side, "joints")`);
    hand_sides: the PH side each target hand follows, whose fingers its touches hold (a hand not in it: its own
    side, else the first side's); rate_hz [Hz]: frames a second per side (one a tick); noise_rad [rad]: std of the
    Gaussian sensor noise added to each joint; once: play the motion once and hold its last pose (else it repeats,
    through a smooth way back to its start when it ends elsewhere: `motions.return_s`); paused: publish nothing
    until a START control message; play_s [s]: how long to play after a start, then publish nothing more and say
    so (`SourceNode.done`): exactly round(play_s × rate_hz) frames a side (None: until stopped)."""

    hand: str = "paradigmatic"
    scenario: str = "tip_to_tip"
    rate_hz: float = 500.0
    noise_rad: float = 0.0
    seed: int = 0
    once: bool = False
    paused: bool = False
    play_s: float | None = None
    sides: tuple[str, ...] = ("right",)
    hand_sides: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= MAX_RATE_HZ:
            raise ParameterError(f"--rate {self.rate_hz:g}: expected 0 < rate ≤ {MAX_RATE_HZ:g} Hz")
        if self.play_s is not None and not self.play_s > 0:
            raise ParameterError(f"--play-seconds {self.play_s:g}: expected a positive duration [s]")
        scenarios(self.scenario)
        if not self.noise_rad >= 0:
            raise ParameterError(f"--noise {self.noise_rad}: expected a standard deviation ≥ 0 rad")
        if not self.sides or any(check_side(side) != side for side in self.sides):
            raise ParameterError(f"sides {self.sides}: expected right, left or both")
        object.__setattr__(self, "hand_sides", MappingProxyType(dict(self.hand_sides)))


def scenarios(value: str) -> dict[str, str]:
    """{side: scenario} of a scenario setting (`per_side`); `ParameterError` naming an unknown one."""
    chosen = per_side(value, "scenario", DEFAULT_SCENARIO)
    for name in chosen.values():
        if name not in MOTIONS:
            raise ParameterError(f"unknown scenario {name!r}: known scenarios are {', '.join(MOTIONS)}")
    return chosen


class SidePlayer:
    """One side's PH and what it plays: its motion, the grasp hold of its fingers, where it was last."""

    def __init__(self, hand: HandKinematics, side: str, scenario: str, seed: int, motion: Motion | None):
        self.hand, self.side, self.stream = hand, side, ph(side, "joints")
        self.scenario = scenario
        self._fixed_motion = motion is not None
        self.motion = motion or make_motion(scenario, hand)
        self.back_s = return_s(self.motion)  # [s] the motion's way back to its start when it repeats
        self.hold = self._hold_for(scenario)
        self.rng = np.random.default_rng(seed)
        self.last_q: np.ndarray | None = None
        self.return_from: np.ndarray | None = None  # on the way back to the start: where it began [rad]

    def _hold_for(self, scenario: str) -> GraspHold | None:
        rule = GRASP_RULES.get(scenario)
        return None if rule is None else GraspHold(self.hand, rule)

    def restart(self, scenario: str) -> None:
        self.scenario = scenario
        if not self._fixed_motion:
            self.motion = make_motion(scenario, self.hand)
            self.back_s = return_s(self.motion)
        self.hold = self._hold_for(scenario)
        self.last_q, self.return_from = None, None

    def frame(self, t: float, config: SourceConfig) -> HandJoints:
        """The frame at `t` [s] since the start (the way back included, when the motion repeats)."""
        duration, back = self.motion.duration, self.back_s
        if not config.once and duration > 0:
            t %= duration + back
        if config.once or t < duration or back == 0:
            self.return_from = None
            q = self.motion(t)
            if self.hold is not None:
                q = self.hold.apply(q)
        else:
            # The way back starts where the motion (or the grasp holding it) left the hand, which lets go.
            if self.return_from is None:
                self.return_from = self.motion(duration) if self.last_q is None else self.last_q
                if self.hold is not None:
                    self.hold.reset()
            q = way_back(self.return_from, self.motion(0.0), (t - duration) / back)
        if config.noise_rad > 0:
            q = self.hand.clamp(q + self.rng.normal(0.0, config.noise_rad, q.shape))
        self.last_q = q
        return HandJoints(
            hand=self.hand.name, positions=q.tolist(), scenario=self.scenario, scenario_time_s=t, side=self.side
        )


class SourceNode:
    """`step(inputs, now_ns)` once a period: controls and the simulators' states (grasp feedback) in, the next PH
    frame of each side (`ph/joints`, `ph/left/joints`) out, none while paused; motion time is the count of running
    ticks over the rate, so the motion plays the same whatever the clock does (`tick_sides()` is the step's
    frames). `hand`, `motion`, `hold` and `scenario` are the first side's (a one-side source's only side)."""

    subscribes = (CONTROL, "th/*/state")

    def __init__(
        self,
        config: SourceConfig,
        rejections: Rejections | None = None,
        log: logging.Logger | None = None,
        motion: Motion | None = None,
    ):
        """`motion` replaces the scenario's (the evaluation plays its own, and keeps the scenario's grasp rule)."""
        self.config = config
        self.rejections = rejections or Rejections(log)
        self.log = log or logging.getLogger("handmap.source")
        given = load_hand(config.hand)
        chosen = scenarios(config.scenario)
        # Right first: the frame a one-side reader (`tick()`) takes, and the order the frames go out in a tick.
        order = sorted(config.sides, key=lambda side: side != "right")
        self.players = {
            side: SidePlayer(primary_for_side(given, side), side, chosen[side], config.seed + i, motion)
            for i, side in enumerate(order)
        }
        self.running = not config.paused
        self._ticks = 0  # running ticks since the motion (re)started
        self._targets: dict[str, HandConfig | None] = {}
        self.done = False  # played for `play_s` since the last start: nothing more until the next

    @property
    def _first(self) -> SidePlayer:
        return next(iter(self.players.values()))

    @property
    def hand(self) -> HandKinematics:
        return self._first.hand

    @property
    def motion(self) -> Motion:
        return self._first.motion

    @property
    def hold(self) -> GraspHold | None:
        return self._first.hold

    @property
    def scenario(self) -> str:
        return self._first.scenario

    @property
    def back_s(self) -> float:
        return self._first.back_s

    @property
    def frames_to_play(self) -> int | None:
        """The frames a start plays per side, `play_s` × rate (None: until stopped)."""
        p = self.config.play_s
        return None if p is None else round(p * self.config.rate_hz)

    @property
    def repeats(self) -> float:
        """How many times the (first side's) motion has been played since the last start, way back included [-]:
        1.0 is once to its end."""
        return times_played(self.motion, self._ticks / self.config.rate_hz)

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        for envelope in inputs:
            if envelope.stream == CONTROL:
                self.on_control(envelope.message)
            elif stream_matches("th/*/state", envelope.stream):
                self.on_state(envelope.message)
        for stream, frame in self.tick_sides():
            yield Envelope(stream, frame)

    def on_control(self, msg: Control) -> None:
        """A START (re)starts every side, with the scenarios it names (`per_side`: one for both, or each side's;
        a side it does not name keeps its own); a STOP stops them."""
        if msg.action == Control.START:
            chosen: dict[str, str] = {}
            if msg.scenario:
                try:
                    named = per_side(msg.scenario, "START", "")
                except ParameterError as exc:
                    self.rejections.reject(MessageError("unknown_scenario", str(exc)), "control")
                    return
                chosen = {side: name for side, name in named.items() if name}
                unknown = sorted({name for name in chosen.values() if name not in MOTIONS})
                if unknown:
                    self.rejections.reject(MessageError("unknown_scenario", f"START of {unknown}"), "control")
                    return
            for side, player in self.players.items():
                player.restart(chosen.get(side, player.scenario))
            self._ticks = 0
            self.running, self.done = True, False
        elif msg.action == Control.STOP:
            self.running = False

    def on_state(self, state: HandState) -> list[str]:
        """Apply grasp feedback from a simulator's state to the PH its hand follows; returns the PH fingers newly
        stopped (none on the way back to the start: the hand lets go of the object)."""
        target = self._target(state.hand)
        if target is None:
            return []
        side = self.config.hand_sides.get(target.name, target.side)
        player = self.players.get(side, self._first)
        if player.hold is None or player.last_q is None or player.return_from is not None:
            return []
        sources = {target.finger(f).source for f in object_touches(state, target)}
        new = player.hold.update(sources, player.last_q)
        if new:
            self.log.info("%s touched the object: holding the %s PH's %s", state.hand, player.side, ", ".join(new))
        return new

    def _target(self, hand: str) -> HandConfig | None:
        if hand not in self._targets:
            try:
                self._targets[hand] = load_hand(hand).config
            except HandmapError:  # a hand this machine does not know: nothing to hold by
                self._targets[hand] = None
        return self._targets[hand]

    def tick_sides(self) -> list[tuple[str, HandJoints]]:
        """This tick's frame of each side, as (stream, frame); none while paused or done."""
        if not self.running or self.done:
            return []
        if (n := self.frames_to_play) is not None and self._ticks >= n:
            self.done = True
            self.log.info(
                "played %s for %g s, %.2f times through its %g s: %d frames a side",
                ", ".join(f"{p.side} {p.scenario}" for p in self.players.values()),
                n / self.config.rate_hz,
                self.repeats,
                self.motion.duration,
                n,
            )
            return []
        t = self._ticks / self.config.rate_hz
        self._ticks += 1
        return [(player.stream, player.frame(t, self.config)) for player in self.players.values()]

    def tick(self) -> HandJoints | None:
        """The first side's frame of this tick (a one-side source's only one), None while paused or done."""
        frames = self.tick_sides()
        return frames[0][1] if frames else None


class PHTransforms:
    """The primary hand's TF tree for its frames, as the simulator's for a target hand (`HandTransforms`): every
    link `ph/<link>` under its URDF parent, the root link and the fingertips under `ph`, from the PH's kinematics.

    For viewers and recordings, not the command path: `build(frame)` after the frame is published (and stamped)
    gives the tree of at most `rate_hz` [Hz] of the frames, chosen by their stamps (`StampRate`: 1000 Hz frames
    give exactly 50 Hz)."""

    def __init__(self, hand: HandKinematics, rate_hz: float = TF_RATE_HZ, side: str = "right"):
        """`side`: the PH's side, which names its frames (`ph_frame`)."""
        self.hand = hand
        self.poses = LinkPoses(hand)
        self.tree = HandTransforms.of(self.poses, prefix=ph_frame(side))
        self.rate = StampRate(rate_hz)
        self.due = self.rate.due  # whether a frame stamped so gets a tree
        self.published = 0  # trees built

    def build(self, frame: HandJoints) -> bytes | None:
        """The serialized foxglove.FrameTransforms of a stamped PH frame, stamped as it, if due; None if not due or
        the frame is of another hand."""
        if frame.hand != self.hand.name or len(frame.positions) != self.hand.nq:
            return None
        if not self.due(frame.header.stamp_ns):
            return None
        self.published += 1
        return self.tree.build(*self.poses(np.asarray(frame.positions)), frame.header.stamp_ns)
