"""The glove emulator's logic: a primary-hand motion sampled once a tick, stopped finger by finger by grasp
feedback, started and stopped by control messages; and the primary hand's TF tree for viewers (`PHTransforms`),
at most 50 times a second whatever the frame rate."""

from __future__ import annotations

import logging
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from shared.core.errors import HandmapError, MessageError, ParameterError
from shared.core.pacing import StampRate
from shared.models.hands import HandConfig, HandKinematics, load_hand
from shared.models.hands.kinematics import LinkPoses
from shared.models.human.motions import MOTIONS, Motion, make_motion, return_s, times_played, way_back
from shared.nodes.base import Envelope, Rejections
from shared.nodes.figures.contacts import object_touches
from shared.nodes.grasp import GRASP_RULES, GraspHold
from shared.wire.messages import Control, HandJoints, HandState
from shared.wire.messages.transforms import TF_RATE_HZ, HandTransforms
from shared.wire.transport.keys import CONTROL, PH_JOINTS, stream_matches

MAX_RATE_HZ = 2000.0
PH_FRAME = "ph"  # the primary hand's TF frames: ph/<link> under ph, as a target hand's are <hand>/<link> under <hand>


@dataclass(frozen=True)
class SourceConfig:
    """hand: the primary hand; rate_hz [Hz]: frames a second (one a tick); noise_rad [rad]: std of the Gaussian
    sensor noise added to each joint; once: play the motion once and hold its last pose (else it repeats, through
    a smooth way back to its start when it ends elsewhere: `motions.return_s`); paused: publish nothing until a
    START control message; play_s [s]: how long to play after a start, then publish nothing more and say so
    (`SourceNode.done`): exactly round(play_s × rate_hz) frames (None: until stopped)."""

    hand: str = "paradigmatic"
    scenario: str = "tip_to_tip"
    rate_hz: float = 500.0
    noise_rad: float = 0.0
    seed: int = 0
    once: bool = False
    paused: bool = False
    play_s: float | None = None

    def __post_init__(self) -> None:
        if not 0 < self.rate_hz <= MAX_RATE_HZ:
            raise ParameterError(f"--rate {self.rate_hz:g}: expected 0 < rate ≤ {MAX_RATE_HZ:g} Hz")
        if self.play_s is not None and not self.play_s > 0:
            raise ParameterError(f"--play-seconds {self.play_s:g}: expected a positive duration [s]")
        if self.scenario not in MOTIONS:
            raise ParameterError(f"unknown scenario {self.scenario!r}: known scenarios are {', '.join(MOTIONS)}")
        if not self.noise_rad >= 0:
            raise ParameterError(f"--noise {self.noise_rad}: expected a standard deviation ≥ 0 rad")


class SourceNode:
    """`step(inputs, now_ns)` once a period: controls and the simulators' states (grasp feedback) in, the next PH
    frame (`ph/joints`) out, none while paused; motion time is the count of running ticks over the rate, so the
    motion plays the same whatever the clock does (`tick()` is the step's frame)."""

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
        self.hand = load_hand(config.hand)
        self.scenario = config.scenario
        self.running = not config.paused
        self._fixed_motion = motion is not None
        self.motion = motion or make_motion(config.scenario, self.hand)
        self.back_s = return_s(self.motion)  # [s] the motion's way back to its start when it repeats
        self.hold = self._hold_for(config.scenario)
        self._rng = np.random.default_rng(config.seed)
        self._ticks = 0  # running ticks since the motion (re)started
        self._last_q: np.ndarray | None = None
        self._return_from: np.ndarray | None = None  # on the way back to the start: where it began [rad]
        self._targets: dict[str, HandConfig | None] = {}
        self.done = False  # played for `play_s` since the last start: nothing more until the next

    @property
    def frames_to_play(self) -> int | None:
        """The frames a start plays, `play_s` × rate (None: until stopped)."""
        p = self.config.play_s
        return None if p is None else round(p * self.config.rate_hz)

    @property
    def repeats(self) -> float:
        """How many times the motion has been played since the last start, way back included [-]: 1.0 is once
        to its end."""
        return times_played(self.motion, self._ticks / self.config.rate_hz)

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        for envelope in inputs:
            if envelope.stream == CONTROL:
                self.on_control(envelope.message)
            elif stream_matches("th/*/state", envelope.stream):
                self.on_state(envelope.message)
        frame = self.tick()
        if frame is not None:
            yield Envelope(PH_JOINTS, frame)

    def _hold_for(self, scenario: str) -> GraspHold | None:
        rule = GRASP_RULES.get(scenario)
        return None if rule is None else GraspHold(self.hand, rule)

    def on_control(self, msg: Control) -> None:
        if msg.action == Control.START:
            if msg.scenario and msg.scenario not in MOTIONS:
                self.rejections.reject(MessageError("unknown_scenario", f"START of {msg.scenario!r}"), "control")
                return
            self.scenario = msg.scenario or self.scenario
            if not self._fixed_motion:
                self.motion = make_motion(self.scenario, self.hand)
                self.back_s = return_s(self.motion)
            self.hold = self._hold_for(self.scenario)
            self._ticks, self._last_q, self._return_from = 0, None, None
            self.running, self.done = True, False
        elif msg.action == Control.STOP:
            self.running = False

    def on_state(self, state: HandState) -> list[str]:
        """Apply grasp feedback from a simulator's state; returns the PH fingers newly stopped (none on the way
        back to the start: the hand lets go of the object)."""
        if self.hold is None or self._last_q is None or self._return_from is not None:
            return []
        target = self._target(state.hand)
        if target is None:
            return []
        sources = {target.finger(f).source for f in object_touches(state, target)}
        new = self.hold.update(sources, self._last_q)
        if new:
            self.log.info("%s touched the object: holding PH %s", state.hand, ", ".join(new))
        return new

    def _target(self, hand: str) -> HandConfig | None:
        if hand not in self._targets:
            try:
                self._targets[hand] = load_hand(hand).config
            except HandmapError:  # a hand this machine does not know: nothing to hold by
                self._targets[hand] = None
        return self._targets[hand]

    def tick(self) -> HandJoints | None:
        if not self.running or self.done:
            return None
        if (n := self.frames_to_play) is not None and self._ticks >= n:
            self.done = True
            self.log.info(
                "played %s for %g s, %.2f times through its %g s: %d frames",
                self.scenario,
                n / self.config.rate_hz,
                self.repeats,
                self.motion.duration,
                n,
            )
            return None
        t = self._ticks / self.config.rate_hz
        self._ticks += 1
        duration, back = self.motion.duration, self.back_s
        if not self.config.once and duration > 0:
            t %= duration + back
        if self.config.once or t < duration or back == 0:
            self._return_from = None
            q = self.motion(t)
            if self.hold is not None:
                q = self.hold.apply(q)
        else:
            # The way back starts where the motion (or the grasp holding it) left the hand, which lets go.
            if self._return_from is None:
                self._return_from = self.motion(duration) if self._last_q is None else self._last_q
                if self.hold is not None:
                    self.hold.reset()
            q = way_back(self._return_from, self.motion(0.0), (t - duration) / back)
        if self.config.noise_rad > 0:
            q = self.hand.clamp(q + self._rng.normal(0.0, self.config.noise_rad, q.shape))
        self._last_q = q
        return HandJoints(hand=self.hand.name, positions=q.tolist(), scenario=self.scenario, scenario_time_s=t)


class PHTransforms:
    """The primary hand's TF tree for its frames, as the simulator's for a target hand (`HandTransforms`): every
    link `ph/<link>` under its URDF parent, the root link and the fingertips under `ph`, from the PH's kinematics.

    For viewers and recordings, not the command path: `build(frame)` after the frame is published (and stamped)
    gives the tree of at most `rate_hz` [Hz] of the frames, chosen by their stamps (`StampRate`: 1000 Hz frames
    give exactly 50 Hz)."""

    def __init__(self, hand: HandKinematics, rate_hz: float = TF_RATE_HZ):
        self.hand = hand
        self.poses = LinkPoses(hand)
        self.tree = HandTransforms.of(self.poses, prefix=PH_FRAME)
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
