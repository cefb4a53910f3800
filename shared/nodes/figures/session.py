"""The figures of a running session, computed from the messages alone: per-stage latency from the lineage
stamps, achieved rate and period jitter per stream from the publishers' stamps, drops from sequence gaps,
rejected inputs from the services' status, the mapping's quality per finger, and a robot's tracking
(shared/nodes/figures/robot.py) where a robot's state takes a simulator's place. A session with a left PH has a
`sides` block besides: each side's PH stream, rate, hands and their stage latencies (the top-level figures stay
those of every hand together, as a one-side session's are).

`SessionMetrics.add(key, message, log_ns)` (or `add_batch`, a stream's run of messages) takes every decoded
message of a session in any order; `summary()` gives the summary.json figures. The metrics logger service feeds
it; tests feed it recorded messages.
"""

from __future__ import annotations

import math
from collections import defaultdict, deque
from collections.abc import Callable
from typing import Any

import numpy as np
from google.protobuf.message import Message

from shared.algorithms.figures.quality import Quality, QualityMeans
from shared.algorithms.figures.stats import STAGES, Histogram, stage_latencies_ns, weighted_percentile
from shared.core.sides import SIDES
from shared.models.hands import HandKinematics, load_hand
from shared.nodes.figures.collisions import CollisionFigures
from shared.nodes.figures.contacts import ObjectContacts
from shared.nodes.figures.keypoint_input import KeypointInputMetrics
from shared.nodes.figures.pinch import TouchGaps
from shared.nodes.figures.robot import RobotFigures
from shared.wire.messages import (
    HandKeypoints,
    HandState,
    JointCommand,
    KeypointFit,
    MappingInfo,
    ServiceStatus,
    has_header,
)
from shared.wire.messages.status import ServiceStatuses
from shared.wire.transport.keys import Keys, ph, ph_side

JOIN_WINDOW = 512  # mapping infos kept waiting for their command (and back), per hand


class StreamStats:
    """One stream's count, span, periods (per publisher, consecutive stamps) and sequence gaps, in constant memory:
    the logger of a long session keeps figures, not samples."""

    RECENT = 2048  # stamps kept for the live rate

    def __init__(self) -> None:
        self.recent: deque[int] = deque(maxlen=self.RECENT)
        self.held = 0  # messages that repeat a held value (stale commands): in the sequence, not in rate or jitter
        self.periods = Histogram()
        self.last_seq: dict[str, int] = {}
        self.last_stamp: dict[str, int] = {}
        self.first_ns = self.last_ns = 0
        self.gaps = 0
        self.count = 0
        self.ends_held = False  # the newest message (by sequence) repeats a held value: the stream ended stale

    def add(self, publisher: str, seq: int, stamp_ns: int, held: bool = False) -> None:
        last = self.last_seq.get(publisher)
        if last is not None and seq > last + 1:
            self.gaps += seq - last - 1
        if last is None or seq > last:
            self.ends_held = held
        self.last_seq[publisher] = seq
        if held:
            self.held += 1
            return
        if self.count == 0 or stamp_ns < self.first_ns:
            self.first_ns = stamp_ns
        self.last_ns = max(self.last_ns, stamp_ns)
        self.count += 1
        self.recent.append(stamp_ns)
        previous = self.last_stamp.get(publisher)
        if previous is not None and stamp_ns > previous:
            self.periods.add(stamp_ns - previous)
        self.last_stamp[publisher] = stamp_ns

    def rate_hz(self) -> float:
        span = self.last_ns - self.first_ns
        return (self.count - 1) / (span / 1e9) if self.count > 1 and span > 0 else 0.0

    def jitter_p99_us(self, requested_hz: float | None) -> float:
        """p99 of |period − nominal| [µs]; nominal = 1/requested rate, else the median period."""
        h = self.periods
        if h.count < 2:
            return 0.0
        nominal = 1e9 / requested_hz if requested_hz else h.percentile(50)
        centers = h.centers()
        deviation = np.abs(centers - nominal)
        used = h.counts > 0
        return weighted_percentile(deviation[used], h.counts[used], 99, 0.0, math.inf) / 1e3


class SessionMetrics:
    def __init__(
        self,
        keys: Keys,
        requested_hz: dict[str, float] | None = None,
        primary: str = "paradigmatic",
        hands: dict[str, str] | None = None,
        score_period_ns: int = 0,
    ):
        """`hands`: where to load each hand the messages name (name -> a name or a folder: a hand given by path
        has a name the registry may not know); a hand not in it is looked up by its name. `score_period_ns` > 0
        samples the mapping's quality and tip-gap figures (forward kinematics per frame): per hand, the first mapped
        frame (its mapping info and command both in) of each period of PH stamps is scored, and the others are not
        even paired. Latencies, rates, jitter and gaps always cover every message."""
        self.keys = keys
        self.score_period_ns = score_period_ns
        self._scored_period: dict[str, int] = {}  # per hand: the PH-stamp period last scored
        self.requested = requested_hz or {}
        self.primary = primary
        self.hands = dict(hands or {})
        self.streams: dict[str, StreamStats] = defaultdict(StreamStats)
        self.stages: dict[str, Histogram] = {s: Histogram() for s in STAGES}
        # Per PH side: the stages of the commands of the hands that follow it (a hand's side from its mapping
        # infos' primary hand: its receipts before the first info are in `stages` alone).
        self.hand_sides: dict[str, str] = {}
        self.side_stages: dict[str, dict[str, Histogram]] = {}
        self.status = ServiceStatuses()  # per service, summed over its incarnations (restarts)
        self.quality: dict[str, tuple[Quality, QualityMeans]] = {}
        self.touch: dict[str, TouchGaps] = {}  # per hand: the tip-to-tip gaps while the PH tips touch
        self.collisions: dict[str, CollisionFigures] = defaultdict(CollisionFigures)  # per hand: self-collision
        self._pending_info: dict[str, dict[tuple, MappingInfo]] = defaultdict(dict)
        self._pending_cmd: dict[str, dict[tuple, JointCommand]] = defaultdict(dict)
        self.robots: dict[str, RobotFigures] = {}  # per robot hand (`--robot`): from its first measured state
        self.input = KeypointInputMetrics(
            self.load_hand, self.hand_sides.get
        )  # the `input` block, for sessions driven by hand keypoints
        self.contacts = ObjectContacts(self.load_hand)  # the `object_contacts` block: what the hands grasp
        # What each message type adds beyond its stream's figures (`add_batch`).
        # (Each taker takes its own type's messages: `Any` stands for "the key's type".)
        self._takers: dict[type, Callable[[Any], None]] = {
            HandState: self._take_state,
            MappingInfo: self._take_info,
            JointCommand: self._take_command,
            ServiceStatus: self._take_status,
            HandKeypoints: self.input.add,
            KeypointFit: self.input.add,
        }
        # Observers of what the metrics see (the viewer): called with (hand, stage values) etc.
        self.on_receipt: Callable[[str, int, dict[str, int]], None] | None = None  # stage latencies [ns]

    def load_hand(self, hand: str) -> HandKinematics:
        return load_hand(self.hands.get(hand, hand))

    def stream_name(self, key: str) -> str:
        return key.removeprefix(self.keys.prefix + "/")

    def add(self, key: str, message: Message, log_ns: int) -> None:
        """One message; raises what its figures failed with (`add_batch` for a stream's run of messages)."""
        failures = self.add_batch(key, [message], log_ns)
        if failures:
            raise failures[0]

    def add_batch(self, key: str, messages: list[Message], log_ns: int) -> list[Exception]:
        """Messages of one stream (one type: a publisher's batch, or a single message), in order. Returns what the
        figures of any of them failed with (a vector of the wrong length, say): those are left out, the others
        taken. One stream's run at once keeps the per-message work to its figures (a 1 kHz stream's batch of ten
        costs one look-up of its stream and type, not ten)."""
        stats = self.streams[self.stream_name(key)]
        kind = type(messages[0])
        if has_header(kind):  # type: ignore[arg-type]  # (see `decode`: a class is hashable)
            # A mapper republishes its last command, marked stale, while its input is missing (10 Hz): those
            # repeats would stretch the command stream's span and lower its achieved rate.
            # A robot's stale state (the ros2 service's repeat of the last one) is such a repeat too.
            commands, states = kind is JointCommand, kind is HandState
            headed: list[Any] = messages  # handmap messages, each with a header (a JointCommand has `stale`)
            for m in headed:
                h = m.header
                held = (commands and m.stale) or (states and m.state_stale)
                stats.add(h.publisher, h.seq, h.stamp_ns, held)
        else:
            for _ in messages:
                stats.add("", 0, log_ns)
        take = self._takers.get(kind)
        failures: list[Exception] = []
        if take is not None:
            for m in messages:
                try:
                    take(m)
                except Exception as exc:
                    failures.append(exc)
        return failures

    def _take_state(self, state: HandState) -> None:
        if state.measured_by:
            robot = self.robots.get(state.hand)
            if robot is None:
                robot = self.robots[state.hand] = RobotFigures(self.load_hand(state.hand), state.measured_by)
            robot.add_state(state)
            if state.state_stale:  # a repeat of the last state: its receipts are new, its joints and tips are not
                self._receipts(state, tips=False)
                return
        self._receipts(state)
        self.collisions[state.hand].add_state(state)
        self.input.add(state)
        self.contacts.add(state)

    def _take_info(self, info: MappingInfo) -> None:
        if info.hand not in self.hand_sides:
            self.hand_sides[info.hand] = self.load_hand(info.primary_hand or self.primary).config.side
            self.side_stages.setdefault(self.hand_sides[info.hand], {s: Histogram() for s in STAGES})
        self.collisions[info.hand].add_info(info)
        if self._unscored(info):
            self._join(info.hand, info=info)

    def _take_command(self, command: JointCommand) -> None:
        robot = self.robots.get(command.hand)
        if robot is not None:
            robot.add_command(command)
        if self._unscored(command):
            self._join(command.hand, command=command)
        self.input.add(command)

    def _take_status(self, status: ServiceStatus) -> None:
        self.status.add(status)

    def _receipts(self, state: HandState, tips: bool = True) -> None:
        if tips and state.hand in self.touch:
            self.touch[state.hand].add_state(state)
        side = self.hand_sides.get(state.hand)
        by_side = None if side is None else self.side_stages[side]
        for r in state.receipts:
            values = stage_latencies_ns(r)
            for stage, v in values.items():
                self.stages[stage].add(v)
                if by_side is not None:
                    by_side[stage].add(v)
            if self.on_receipt is not None:
                self.on_receipt(state.hand, r.lineage.source_stamp_ns, values)

    def _unscored(self, message: MappingInfo | JointCommand) -> bool:
        """Whether the frame `message` was mapped from is in a period of PH stamps not yet scored for its hand."""
        if not self.score_period_ns:
            return True
        return message.lineage.source_stamp_ns // self.score_period_ns != self._scored_period.get(message.hand)

    def _join(self, hand: str, info: MappingInfo | None = None, command: JointCommand | None = None) -> None:
        msg = info or command
        assert msg is not None  # every caller gives one of the two
        key = (msg.header.publisher, msg.lineage.source_seq, msg.lineage.source_stamp_ns)
        if info is not None:
            command = self._pending_cmd[hand].pop(key, None)
            if command is None:
                self._remember(self._pending_info[hand], key, info)
                return
        else:
            assert command is not None  # (no info: the command is given)
            info = self._pending_info[hand].pop(key, None)
            if info is None:
                self._remember(self._pending_cmd[hand], key, command)
                return
        self._score(hand, info, command)

    @staticmethod
    def _remember(pending: dict, key: tuple, value: Message) -> None:
        pending[key] = value
        if len(pending) > JOIN_WINDOW:
            pending.pop(next(iter(pending)))

    def _score(self, hand: str, info: MappingInfo, command: JointCommand) -> None:
        if self.score_period_ns:
            self._scored_period[hand] = info.lineage.source_stamp_ns // self.score_period_ns
        if hand not in self.quality:
            quality = Quality(self.load_hand(info.primary_hand or self.primary), self.load_hand(hand))
            self.quality[hand] = (quality, QualityMeans(quality.fingers))
            self.touch[hand] = TouchGaps(quality.primary, quality.target)
        quality, means = self.quality[hand]
        k = {f.finger: f.k for f in info.fingers}
        q_primary, q_target = np.array(info.primary_positions), np.array(command.positions)
        ph_tips = quality.primary.tip_positions(q_primary)  # once, for both figures (a bad vector raises here)
        means.add(quality, q_primary, q_target, k, ph_tips)
        lineage = info.lineage
        self.touch[hand].add_mapped(lineage.source_seq, lineage.source_stamp_ns, q_primary, q_target, ph_tips)

    def summary(self, files: dict[str, str | None] | None = None) -> dict:
        latency = {s: h.percentiles_us() for s, h in self.stages.items() if h.count}
        rates = {}
        for name, st in sorted(self.streams.items()):
            requested = self.requested.get(name) or self._requested_for(name)
            rates[name] = {
                "requested": requested,
                "achieved": st.rate_hz(),
                "jitter_p99_us": st.jitter_p99_us(requested),
                "messages": st.count,
                "held": st.held,
                "ends_held": st.ends_held,
            }
        drops_by_stream = {name: st.gaps for name, st in sorted(self.streams.items()) if st.gaps}
        rejected: dict[str, int] = defaultdict(int)
        rejected_by_service = {}
        for service, status in sorted(self.status.items()):
            if status.rejected:
                rejected_by_service[service] = dict(status.rejected)
            for reason, n in status.rejected.items():
                rejected[reason] += n
        out = {
            "latency_us": latency,
            "rates_hz": rates,
            "drops": int(sum(drops_by_stream.values())),
            "drops_by_stream": drops_by_stream,
            "rejected": int(sum(rejected.values())),
            "rejected_by_reason": dict(rejected),
            "rejected_by_service": rejected_by_service,
            # Services the launcher restarted, and how often: their counts above are summed over their processes.
            "restarts_by_service": {
                service: self.status.incarnations(service) - 1
                for service in sorted(self.status)
                if self.status.incarnations(service) > 1
            },
            "mapping": {hand: self._mapping(hand) for hand in sorted(self.quality)},
            "object_contacts": self.contacts.figures(),
            # per hand: the collision step's changes and closest approach, the simulator's self-contacts
            "collisions": {hand: figures.summary() for hand, figures in sorted(self.collisions.items())},
            "files": files or {},
        }
        if sides := self._sides(rates):
            out["sides"] = sides
        if self.robots:
            out["robot"] = {hand: robot.summary() for hand, robot in sorted(self.robots.items())}
        keypoints = self.streams.get("ph/keypoints")
        block = self.input.summary(keypoints.rate_hz() if keypoints else 0.0, self.status)
        if block is not None:
            out["input"] = block
        return out

    def _mapping(self, hand: str) -> dict[str, dict]:
        """Per finger: the quality means (`joint_error_rad`, `cartesian_error_norm`) and the tip-to-tip gaps
        while the PH tips touch (shared/nodes/figures/pinch.py `TouchGaps.figures`)."""
        means = self.quality[hand][1].means()
        gaps = self.touch[hand].figures()
        return {finger: {**values, **gaps.get(finger, {})} for finger, values in means.items()}

    def _requested_for(self, name: str) -> float | None:
        if name.startswith("status/"):
            return 1.0
        if name.endswith(("/command", "/mapping")) or name == "ph/left/joints":  # (both sides tick together)
            return self.requested.get("ph/joints")
        return None

    def _sides(self, rates: dict[str, dict]) -> dict[str, dict]:
        """Per PH side of a session with a left PH (none for the right alone: its figures are the top-level ones):
        its frames' stream and rate, the hands that followed it, and the stage latencies of their commands."""
        if not any((ph_side(name) or ("",))[0] == "left" for name in rates):
            return {}
        out = {}
        for side in SIDES:
            stream = ph(side, "joints")
            hands = sorted(h for h, s in self.hand_sides.items() if s == side)
            if stream not in rates and not hands:
                continue
            r = rates.get(stream, {})
            stages = self.side_stages.get(side, {})
            out[side] = {
                "stream": stream,
                "frames": r.get("messages", 0),
                "requested_hz": r.get("requested"),
                "achieved_hz": r.get("achieved", 0.0),
                "hands": hands,
                "latency_us": {s: h.percentiles_us() for s, h in stages.items() if h.count},
            }
        return out
