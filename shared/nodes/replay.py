"""Recordings played again: the primary-hand frames into a graph (`handmap replay FILE`, `source --replay`), each
due at its recorded time from the first, divided by the speed, as a fresh frame of its own; and every message as
recorded, for observing nodes run offline (`RecordingPlayer`)."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence

from shared.core.errors import ParameterError
from shared.nodes.base import Envelope
from shared.wire.messages import HandJoints
from shared.wire.recording.reader import Recorded
from shared.wire.transport.keys import Keys, ph


class ReplayNode:
    """`step(inputs, now_ns)` yields the frames due by `now_ns`, each on its side's stream (`ph/joints`,
    `ph/left/joints`: a frame without a side is the right PH's); the first step starts the clock of the replay.
    `next_due_ns()` says when the next one is due (None when done: after the last frame, unless `loop`, which
    starts over)."""

    subscribes: tuple[str, ...] = ()

    def __init__(self, frames: Sequence[HandJoints], speed: float = 1.0, loop: bool = False):
        if not speed > 0:
            raise ParameterError(f"--speed {speed}: expected a positive factor")
        if not frames:
            raise ParameterError("no primary-hand frames to replay")
        # Both sides' frames in one timeline, each due at its stamp.
        self.frames, self.speed, self.loop = sorted(frames, key=lambda f: f.header.stamp_ns), speed, loop
        self._first_ns = self.frames[0].header.stamp_ns
        self._start_ns: int | None = None  # the node's clock at the replay's (or this loop's) start
        self._next = 0  # index of the next frame to yield
        self.published = 0

    @property
    def duration_s(self) -> float:
        return (self.frames[-1].header.stamp_ns - self._first_ns) / 1e9

    def next_due_ns(self) -> int | None:
        if self._next >= len(self.frames):
            return None
        if self._start_ns is None:
            return 0  # at once
        return self._start_ns + round((self.frames[self._next].header.stamp_ns - self._first_ns) / self.speed)

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        if self._start_ns is None:
            self._start_ns = now_ns
        while (due := self.next_due_ns()) is not None and due <= now_ns:
            message = HandJoints()
            message.CopyFrom(self.frames[self._next])
            message.ClearField("lineage")  # a replayed frame is its own source: end to end starts at its stamp
            self._next += 1
            self.published += 1
            if self._next == len(self.frames) and self.loop:
                self._next, self._start_ns = 0, now_ns
            yield Envelope(ph(message.side or "right", "joints"), message)


class RecordingPlayer:
    """A recording's messages played again as recorded, for the nodes that observe a session (the metrics
    logger's figures offline): `step(inputs, now_ns)` yields, as the bytes recorded, every message logged up to
    `now_ns` after the first; `done` once all are out."""

    subscribes: tuple[str, ...] = ()

    def __init__(self, records: Iterable[Recorded], keys: Keys):
        self._records = iter(records)
        self._keys = keys
        self._next: Recorded | None = next(self._records, None)
        self._first_ns = None if self._next is None else self._next.log_time_ns
        self.played = 0

    @property
    def done(self) -> bool:
        return self._next is None

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        while (
            self._next is not None and self._first_ns is not None and self._next.log_time_ns - self._first_ns <= now_ns
        ):
            record, self._next = self._next, next(self._records, None)
            self.played += 1
            yield Envelope(self._keys.stream(record.topic), record.data)
