"""The mapper's logic: each primary-hand frame checked, mapped to one target hand's joint command, the command
checked once more before it leaves; of frames waiting behind each other, the outdated ones skipped; the last
command held (marked stale) while frames stop; parameters changed by control messages between frames."""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from shared.algorithms.mapping import build_mapper
from shared.algorithms.mapping.mapper import Mapper, MappingResult, MappingSession
from shared.core.errors import HandmapError, MessageError, ParameterError
from shared.core.pacing import StampRate
from shared.nodes.base import Envelope, Rejections
from shared.wire.messages import Control, HandJoints, JointCommand, MappingInfo
from shared.wire.messages.checks import FrameCheck
from shared.wire.transport.keys import CONTROL, ph, th

STALE_REPEAT_NS = 100_000_000  # [ns] while the input is stale, the held command is sent again this often
# A frame with a newer one waiting behind it is mapped only if it was published at most BACKLOG_PERIODS frame
# periods ago (the frames' own period, measured; at least BACKLOG_AGE_NS): a burst (a late source tick, a mapper
# thread kept waiting a moment) is mapped frame by frame, a standing queue (a mapper that cannot keep up) is not,
# where every frame would wait for the ones before it.
BACKLOG_AGE_NS = 2_000_000  # [ns]
BACKLOG_PERIODS = 2
PERIOD_SMOOTHING = 0.05  # weight of the newest step in the measured frame period


def parse_overrides(items: list[str]) -> dict[str, object]:
    """`--param NAME=VALUE` items as parameter overrides (values read as JSON where they parse)."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise HandmapError(f"--param {item!r}: expected NAME=VALUE, e.g. r_in=0.02")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


@dataclass(frozen=True)
class MapperConfig:
    """hand: the target hand (name or folder); overrides: mapping parameters over the hand's defaults (`mode`
    among them); stale_after_ns [ns]: no PH frame for this long holds the last command; max_rate_hz [Hz]: map at
    most this many frames a second, chosen by their source stamps (None: every frame); side: the side of the PH
    whose frames it maps (`ph/joints` the right's, `ph/left/joints` the left's), `primary` the PH model of it."""

    hand: str
    primary: str = "paradigmatic"
    overrides: Mapping[str, object] = field(default_factory=lambda: MappingProxyType({}))
    stale_after_ns: int = 50_000_000
    max_rate_hz: float | None = None
    side: str = "right"

    def __post_init__(self) -> None:
        object.__setattr__(self, "overrides", MappingProxyType(dict(self.overrides)))


class MapperNode:
    """`step(inputs, now_ns)`: its side's PH frames (`ph/joints` or `ph/left/joints`) and controls in; a command
    (`th/<hand>/command`) and its mapping info (`th/<hand>/mapping`) out per frame mapped, or, with no frame, the
    held command while frames have stopped. Inside: `on_frame(frame, now_ns)` → the command (None if the frame
    was rejected, or is not one to map at `max_rate_hz`), then `mapping_info()` describes how it was made;
    `poll(now_ns)` → the held command.

    `now_ns` is the node's clock [ns], the one the frames' stamps are on (wall-clock time in a service)."""

    def __init__(
        self,
        config: MapperConfig,
        rejections: Rejections | None = None,
        log: logging.Logger | None = None,
        mapper: Mapper | None = None,
        clock: Callable[[], int] | None = None,
    ):
        """`mapper`: one already built for this config (the evaluation builds its own), else built here; `clock`:
        when the frames of one step wait behind each other in real time (a service's wall clock [ns]), what tells
        when each one's mapping starts; None: the step's `now_ns` for every frame (lock-step, where no time passes
        within a step)."""
        self.config = config
        self.clock = clock
        self.log = log or logging.getLogger("handmap.mapper")
        self.rejections = rejections or Rejections(self.log)
        self.overrides = dict(config.overrides)
        self.session = MappingSession(mapper or build_mapper(config.primary, config.hand, self.overrides))
        mapper = self.session.mapper
        self.hand = mapper.target
        if mapper.primary.config.side != config.side:
            raise ParameterError(
                f"primary hand {mapper.primary.name!r} is a {mapper.primary.config.side} hand: it cannot be the "
                f"{config.side} side's frames"
            )
        self._frames_stream = ph(config.side, "joints")
        self.subscribes = (self._frames_stream, CONTROL)
        self._command_stream, self._mapping_stream = th(self.hand.name, "command"), th(self.hand.name, "mapping")
        self.check = FrameCheck(mapper.primary)
        self._parameters_json = json.dumps(mapper.params.as_dict(), sort_keys=True)
        self._pending: Control | None = None
        self._last: tuple[HandJoints, JointCommand, MappingResult] | None = None
        self.last_frame_ns: int | None = None
        self.stale = False
        self.session_stopped = False  # a STOP came: frames that stop are the session's end
        self.stale_holds = 0  # times the input went stale
        self.other_publishers = 0  # publishers of PH frames that appeared beside the first
        self._last_repeat_ns = 0
        # Below the source's rate: the frames to map, chosen by their stamps (the clock they were made on).
        self.rate = None if config.max_rate_hz is None else StampRate(config.max_rate_hz)
        self.decimated = 0  # checked frames left unmapped by `max_rate_hz` (not superseded: chosen, not lost)
        self.frame_period_ns = 0.0  # [ns] the frames' period, measured (0 until two frames)
        self._previous_header: tuple[int, int] | None = None  # (seq, stamp_ns) of the last checked frame
        self.resumed_stamp_ns: int | None = None  # [ns] the source stamp of the command `resume_from` went on from
        self.predecessor_mapped = 0  # frames skipped as the predecessor's (stamped at or before that command's)

    def resume_from(self, command: JointCommand) -> bool:
        """Go on from the last command of the process this one takes over from (a standby, when the live mapper
        died): the next frame is warm-started and velocity-limited against that command, as the predecessor would
        have mapped it, so the hand moves on from where it was instead of jumping; frames the predecessor had
        mapped (stamped at or before that command's frame) are skipped. A command that is not this hand's, or not
        a command this node could have sent (length, finite, limits), is ignored: False."""
        hand = self.hand
        q = np.asarray(command.positions, dtype=float)
        if command.hand != hand.name or q.shape != (hand.nq,) or not ((q >= hand.lower) & (q <= hand.upper)).all():
            self.log.warning("the predecessor's last command does not fit %s: starting afresh", hand.name)
            return False
        stamp_ns = command.lineage.source_stamp_ns
        self.session.resume(q, stamp_ns)
        self.resumed_stamp_ns = stamp_ns
        return True

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        """The frames among `inputs` mapped oldest first, each yielded as command then mapping info (the info built
        once the command is out); a frame that a newer one waits behind is skipped when `outdated`. No frame: the
        held command, when one is due."""
        frames = []
        for envelope in inputs:
            if envelope.stream == self._frames_stream:
                frames.append(envelope.message)
            elif envelope.stream == CONTROL:
                self.on_control(envelope.message)
        if not frames:
            held = self.poll(now_ns)
            if held is not None:
                yield Envelope(self._command_stream, held)
            return
        newest = len(frames) - 1
        for i, frame in enumerate(frames):
            started_ns = now_ns if i == 0 or self.clock is None else self.clock()  # the wait behind a frame is before
            if i < newest and self.outdated(frame, started_ns):
                continue
            command = self.on_frame(frame, started_ns)
            if command is not None:
                yield Envelope(self._command_stream, command)
                yield Envelope(self._mapping_stream, self.mapping_info())

    def on_control(self, msg: Control) -> None:
        """Parameters change before the next frame (never during one). After a STOP the frames' end is the
        session's, not a fault: the hold that follows is logged as such; a START makes them a fault again."""
        if msg.action == Control.SET_PARAMETERS and msg.hand in ("", self.hand.name):
            self._pending = msg
        elif msg.action in (Control.STOP, Control.START):
            self.session_stopped = msg.action == Control.STOP

    def _apply(self, msg: Control) -> None:
        overrides = dict(self.overrides)
        try:
            overrides.update(json.loads(msg.parameters_json or "{}"))
            if msg.mode:
                overrides["mode"] = msg.mode
            mapper = build_mapper(self.config.primary, self.hand.name, overrides)
        except (HandmapError, ValueError) as exc:
            self.rejections.reject(MessageError("parameters", str(exc)), "control")
            return
        self.overrides = overrides
        previous = self.session
        self.session = MappingSession(mapper)
        # The new mapping goes on from the hand's last command, velocity-limited: its own first pose can be a
        # radian from where the hand is.
        self.session.resume(previous.warm, previous.previous_stamp_ns)
        self._parameters_json = json.dumps(mapper.params.as_dict(), sort_keys=True)
        self.log.info("parameters now %s", self._parameters_json)

    def outdated(self, frame: HandJoints, now_ns: int) -> bool:
        """Whether `frame`, which a newer frame waits behind, is too old to map at `now_ns` (older than
        `BACKLOG_PERIODS` frame periods, at least `BACKLOG_AGE_NS`): then it is skipped, and counted as superseded
        (the next frame's sequence gap)."""
        return now_ns - frame.header.stamp_ns > max(BACKLOG_AGE_NS, BACKLOG_PERIODS * self.frame_period_ns)

    def _measure_period(self, frame: HandJoints) -> None:
        """The frames' period from consecutive checked frames' stamps (per sequence step, so that a superseded
        frame does not count as a long period)."""
        h = self._previous_header
        seq, stamp = frame.header.seq, frame.header.stamp_ns
        if h is not None and seq > h[0] and stamp > h[1]:
            step = (stamp - h[1]) / (seq - h[0])
            if not self.frame_period_ns:
                self.frame_period_ns = step
            else:
                self.frame_period_ns += PERIOD_SMOOTHING * (step - self.frame_period_ns)
        self._previous_header = (seq, stamp)

    def on_frame(self, frame: HandJoints, now_ns: int) -> JointCommand | None:
        if self._pending is not None:
            msg, self._pending = self._pending, None
            self._apply(msg)
        try:
            q_primary = self.check.check(frame, now_ns)
        except MessageError as exc:
            self.rejections.reject(exc, "ph frame")
            return None
        self._measure_period(frame)
        if self.check.another_publisher:
            self.other_publishers += 1
            self.log.error(
                "PH frames from %r beside %s: two sources drive this mapper (another graph on this session?)",
                self.check.another_publisher,
                ", ".join(repr(p) for p in self.check.sequence.last if p != self.check.another_publisher),
            )
        # A frame fitted from keypoints descends from them: end to end starts where the keypoints were taken, and
        # the mapping's time (the velocity limit's steps) is theirs, as `replay --verify` re-maps it.
        origin = frame.lineage if frame.HasField("lineage") else None
        source_seq = frame.header.seq if origin is None else origin.source_seq
        source_stamp_ns = frame.header.stamp_ns if origin is None else origin.source_stamp_ns
        if self.resumed_stamp_ns is not None and source_stamp_ns <= self.resumed_stamp_ns:
            self.predecessor_mapped += 1  # (mapped by the process this one took over from)
            return None
        if self.rate is not None and not self.rate.due(source_stamp_ns):
            self.decimated += 1
            self._frames_arrive(now_ns)  # (not mapped, but the input is not stale)
            return None
        result = self.session.step(q_primary, source_stamp_ns)
        q = result.q
        hand = self.hand
        if not ((q >= hand.lower) & (q <= hand.upper)).all():  # (NaN fails the comparison too)
            # Unreachable by construction; a last gate so that no bad command ever leaves the node.
            self.rejections.reject(MessageError("bad_command", f"mapper produced {q}"), "command")
            self.session.reset()
            return None
        command = JointCommand(hand=hand.name, positions=q.tolist())
        lineage = command.lineage
        lineage.source_seq, lineage.source_stamp_ns = source_seq, source_stamp_ns
        lineage.mapper_received_ns = now_ns
        lineage.mapper_compute_ns = result.compute_ns
        self._frames_arrive(now_ns)
        self._last = (frame, command, result)
        return command

    def _frames_arrive(self, now_ns: int) -> None:
        """A good frame came at `now_ns`: the input is fresh (again)."""
        if self.stale:
            self.stale = False
            self.log.info("PH frames back after %.0f ms: resuming", (now_ns - (self.last_frame_ns or now_ns)) / 1e6)
        self.last_frame_ns = now_ns

    def mapping_info(self) -> MappingInfo | None:
        """How the last command was made: gains, targets and residuals per finger (built after the command is
        sent, so it costs the command path nothing)."""
        if self._last is None:
            return None
        frame, command, result = self._last
        info = MappingInfo(
            hand=self.hand.name,
            mode=self.session.mapper.params.mode,
            ik_iterations=result.iterations,
            converged=result.converged,
            compute_ns=result.compute_ns,
            primary_positions=frame.positions,
            parameters_json=self._parameters_json,
            primary_hand=frame.hand,
        )
        info.lineage.CopyFrom(command.lineage)
        # One tolist() per array rather than a float() per element: this runs on every frame, before the next one.
        rows = zip(
            self.session.mapper.fingers,
            result.k.tolist(),
            result.target_position.tolist(),
            result.position_residual.tolist(),
            result.orientation_residual.tolist(),
        )
        for finger, k, (x, y, z), position_residual, orientation_residual in rows:
            fm = info.fingers.add(
                finger=finger, k=k, position_residual_m=position_residual, orientation_residual_rad=orientation_residual
            )
            target = fm.target
            target.x, target.y, target.z = x, y, z
        step = self.session.mapper.collisions
        if step is not None:  # of the last solve, which made this command
            info.collision_step = True
            info.collision_changed = step.last_rounds != 0
            info.collision_change_rad = step.last_change
            closest = step.closest(result.q, result.k)
            if closest < float("inf"):
                info.collision_closest_m = closest
        return info

    def poll(self, now_ns: int) -> JointCommand | None:
        """While no frame has come for `stale_after_ns`: the last command marked stale, every STALE_REPEAT_NS."""
        if self._last is None or self.last_frame_ns is None:
            return None
        if now_ns - self.last_frame_ns < self.config.stale_after_ns:
            return None
        if not self.stale:
            self.stale, self._last_repeat_ns = True, now_ns - STALE_REPEAT_NS
            self.stale_holds += 1
            if self.session_stopped:
                self.log.info("the session stopped: holding the last command")
            else:
                self.log.warning("no PH frame for %.0f ms: holding the last command", self.config.stale_after_ns / 1e6)
        if now_ns - self._last_repeat_ns < STALE_REPEAT_NS:
            return None
        self._last_repeat_ns = now_ns
        held = JointCommand()
        held.CopyFrom(self._last[1])
        held.stale = True
        return held
