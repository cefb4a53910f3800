"""Content checks of received frames, beyond what decoding catches: the one gate a service's input passes.

Each check raises `MessageError` with a reason tag, so services count rejections by kind (issue: bad input).
"""

from __future__ import annotations

import operator
import time

import numpy as np

from shared.core.errors import MessageError
from shared.models.hands import HandKinematics
from shared.wire.messages import HandJoints, JointCommand, finite_or_raise

# A joint value this far outside its limits is not a sensor's noise but a wrong unit, joint or hand [rad].
PHYSICAL_MARGIN = 0.5
# Timestamps further from this host's clock than this are refused [ns]: clocks of one setup agree to ms.
MAX_FUTURE_NS = 1_000_000_000
MAX_AGE_NS = 10_000_000_000


class SequenceCheck:
    """Per publisher: sequence numbers must increase (a restarted publisher starts again at 1, which is allowed).

    A stream has one publisher by design (one source, one mapper per hand): `check` returns the name of a
    publisher when it is new beside another one, so that the service can say loudly that two drive it."""

    def __init__(self) -> None:
        self.last: dict[str, int] = {}
        self.gaps = 0  # messages missing between consecutive accepted ones

    def check(self, publisher: str, seq: int) -> str | None:
        last = self.last.get(publisher)
        if last is not None and seq <= last and seq != 1:
            raise MessageError("sequence", f"sequence number {seq} from {publisher!r} after {last}")
        if last is not None and seq > last + 1:
            self.gaps += seq - last - 1
        self.last[publisher] = seq
        return publisher if last is None and len(self.last) > 1 else None


def check_stamp(stamp_ns: int, now_ns: int | None = None) -> None:
    now = time.time_ns() if now_ns is None else now_ns
    if stamp_ns > now + MAX_FUTURE_NS:
        raise MessageError("timestamp", f"stamp {(stamp_ns - now) / 1e9:.3f} s in the future")
    if stamp_ns < now - MAX_AGE_NS:
        raise MessageError("timestamp", f"stamp {(now - stamp_ns) / 1e9:.3f} s in the past")


class FrameCheck:
    """Checks HandJoints frames against the primary hand they claim to be from; returns the joint vector."""

    def __init__(self, hand: HandKinematics):
        self.hand = hand
        self._side = hand.config.side
        self.sequence = SequenceCheck()
        self._names = list(hand.joint_names)
        self._limits = list(zip(hand.lower.tolist(), hand.upper.tolist()))
        self._low = hand.lower - PHYSICAL_MARGIN
        self._high = hand.upper + PHYSICAL_MARGIN
        self.another_publisher: str | None = None  # set by the frame whose publisher joined another one

    def check(self, frame: HandJoints, now_ns: int | None = None) -> np.ndarray:
        hand = self.hand
        if (frame.side or "right") != self._side:  # (recordings from before two sides leave it empty: the right)
            raise MessageError(
                "wrong_side", f"a {frame.side or 'right'} hand's frame, this service maps the {self._side} hand's"
            )
        if frame.hand != hand.name:
            raise MessageError("unknown_hand", f"frame of hand {frame.hand!r}, this service maps {hand.name!r}")
        if frame.joint_names and list(frame.joint_names) != self._names:
            unknown = sorted(set(frame.joint_names) - set(self._names))
            detail = f"unknown joints {unknown}" if unknown else "joints in another order than the hand's"
            raise MessageError("joint_names", f"{detail}; expected {self._names}")
        values = list(frame.positions)
        if len(values) != hand.nq:
            raise MessageError("joint_count", f"{len(values)} joint values, {hand.name} has {hand.nq}")
        # This runs first thing on every frame, on a mapper thread just woken, where each numpy call costs
        # several times its warm figure (the numpy version of this check: 42 µs a frame in the 1 kHz graph):
        # the common case, every value within its limits, is one pass of plain comparisons (NaN fails them).
        if all(low <= v <= high for v, (low, high) in zip(values, self._limits)):
            q = np.array(values)
        else:
            q = np.array(values, dtype=float)
            if not ((q >= self._low) & (q <= self._high)).all():
                finite_or_raise(q, "positions")
                i = int(np.flatnonzero((q < self._low) | (q > self._high))[0])
                raise MessageError(
                    "out_of_range",
                    f"{self._names[i]} = {q[i]:.3f} rad is beyond its limits [{hand.lower[i]:.3f}, "
                    f"{hand.upper[i]:.3f}] by more than {PHYSICAL_MARGIN} rad",
                )
            q = hand.clamp(q)
        check_stamp(frame.header.stamp_ns, now_ns)
        self.another_publisher = self.sequence.check(frame.header.publisher, frame.header.seq)
        return q


# [rad] a command this far outside a limit is rounding (the mapper clamps to the limits in float64), not an error.
LIMIT_TOLERANCE = 1e-9


class CommandCheck:
    """Checks a target hand's `JointCommand`s as every receiver of them does (the simulator, the ros2 bridge):
    the hand, the joint count, every value finite and inside the hand's limits, the sequence per publisher.
    Returns the positions [rad] in canonical order."""

    def __init__(self, hand: HandKinematics):
        self.hand = hand
        self.sequence = SequenceCheck()
        self._lows = tuple((hand.lower - LIMIT_TOLERANCE).tolist())  # [rad] per joint, canonical order
        self._highs = tuple((hand.upper + LIMIT_TOLERANCE).tolist())  # [rad]
        self.another_publisher: str | None = None  # set by the command whose publisher joined another one

    def check(self, command: JointCommand) -> list[float]:
        hand = self.hand
        if command.hand != hand.name:
            raise MessageError("unknown_hand", f"command for {command.hand!r}, this service takes {hand.name!r}")
        # A slice copies the repeated field into a list in C; `list(field)` iterates it until the IndexError that
        # ends it, whose message is formatted each time (np.array of the field costs ~7 µs).
        values = command.positions[:]
        if len(values) != hand.nq:
            raise MessageError("joint_count", f"{len(values)} joint values, {hand.name} has {hand.nq}")
        # The common case, every value within its limits, is two passes of comparisons in C (NaN fails them): no
        # Python frame a joint, where this runs on a thread just woken at up to 1 kHz.
        lows, highs = self._lows, self._highs
        if not (all(map(operator.le, lows, values)) and all(map(operator.le, values, highs))):
            finite_or_raise(values, "positions")
            i = next(i for i, v in enumerate(values) if not lows[i] <= v <= highs[i])
            raise MessageError("out_of_limits", f"{hand.joint_names[i]} = {values[i]:.4f} rad is outside its limits")
        self.another_publisher = self.sequence.check(command.header.publisher, command.header.seq)
        return values
