"""`handmap replay FILE --verify`: re-map every recorded frame offline, through the mapper node the service runs,
and compare with the recorded commands. Each hand is re-mapped from the frames of the PH side it followed (its
mapping infos' primary hand: `paradigmatic` the right, `paradigmatic_left` the left; recordings from before two
sides name the right one), and `hands.<hand>.side` says which.

The mapper is a pure function of its inputs and state: the PH frame, the parameters (with the workspace data
they determine) and the warm start, which is the previous command of the same mapper process. Each recorded
MappingInfo carries the frame and the parameters; the warm start is the recorded command of the frame that
process mapped just before (sequence number − 1), or none for the first frame of a process or after a change of
parameters — exactly what the live mapper used; the velocity limit's time step is the difference of the two
frames' stamps, as live. So every frame is checked on its own, bit for bit (on the numeric stack the session
was recorded on: see shared/wire/recording/stack.py), and a recording that starts mid-session (a recorder
restarted after a crash) verifies too: only frames whose predecessor is missing cannot be checked, and are
counted as such. The hands are the recording's own (`shared/wire/recording/hands.py`), so a session with a hand
given by path verifies where that folder is not.

The frames go through a `MapperNode` in lock-step (`shared.nodes.lockstep`), fed by a node that plays them as
the mapper process received them: its frame checks, its last gate and its lineage are the live ones.
"""

from __future__ import annotations

import json
from collections import defaultdict
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from shared.algorithms.mapping import Mapper, resolve_parameters
from shared.nodes.base import Envelope
from shared.nodes.lockstep import LockStep
from shared.nodes.mapper import MapperConfig, MapperNode
from shared.wire.messages import HandJoints, JointCommand, MappingInfo
from shared.wire.recording.hands import RecordedHands
from shared.wire.recording.reader import iter_recorded, session_info
from shared.wire.recording.stack import versions
from shared.wire.transport.keys import ph, th, th_stream

OTHER_STACK_TOLERANCE = 1e-9  # [rad] what another numeric stack's rounding may change in a command
VERIFY_RATE_HZ = 1000.0  # [Hz] the lock-step's rounds (a frame each); the mapping's time is the frames' own stamps


class MappedFrames:
    """The PH frames one mapper process mapped, as its mapping infos recorded them: `pending`, appended by the
    caller, played in order. Each frame carries the recorded frame's source stamps as its lineage, so the mapper
    maps it on the recorded time (the velocity limit's steps) and names its command as live."""

    subscribes: tuple[str, ...] = ()

    def __init__(self, side: str = "right") -> None:
        """`side`: the side of the PH the mapper followed (its frames' stream, `ph(side, "joints")`)."""
        self.pending: list[MappingInfo] = []
        self.side, self.stream = side, ph(side, "joints")

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        while self.pending:
            info = self.pending.pop(0)
            frame = HandJoints(hand=info.primary_hand, positions=info.primary_positions, side=self.side)
            frame.lineage.source_seq = info.lineage.source_seq
            frame.lineage.source_stamp_ns = info.lineage.source_stamp_ns
            yield Envelope(self.stream, frame)


def verify(path: Path) -> dict:
    infos: dict[tuple[str, str], dict[int, MappingInfo]] = defaultdict(dict)  # (hand, publisher) -> seq -> info
    commands: dict[tuple, np.ndarray] = {}
    for record in iter_recorded(path):
        hand_stream = th_stream(record.topic)
        if hand_stream is None:
            continue
        hand, stream = hand_stream
        if stream == "mapping":
            info = MappingInfo.FromString(record.data)
            infos[(hand, info.header.publisher)][info.header.seq] = info
        elif stream == "command":
            c = JointCommand.FromString(record.data)
            key = (c.hand, c.header.publisher, c.lineage.source_seq, c.lineage.source_stamp_ns)
            commands[key] = np.array(c.positions)
    recorded_stack = session_info(path).metadata.get("stack", {})
    current_stack = {name: v or "not installed" for name, v in versions().items()}
    # Bit for bit on the stack the session was recorded on; on another (or one the recording does not name, as
    # recordings made before it was recorded), rounding in the last bits is told apart from a real mismatch.
    same_stack = recorded_stack == current_stack
    tolerance = 0.0 if same_stack else OTHER_STACK_TOLERANCE
    rounding = 0
    hands = RecordedHands(path)
    frames = mismatches = unmatched = unverifiable = 0
    max_diff = 0.0
    per_hand: dict[str, dict[str, int]] = defaultdict(lambda: {"frames": 0, "mismatches": 0})
    hand_sides: dict[str, str] = {}

    def command_of(hand: str, info: MappingInfo) -> np.ndarray | None:
        lin = info.lineage
        return commands.get((hand, info.header.publisher, lin.source_seq, lin.source_stamp_ns))

    for (hand, _publisher), by_seq in sorted(infos.items()):
        first = by_seq[min(by_seq)]
        # The PH side the hand followed: its primary hand's (a recording from before two sides: the right).
        side = hands.load(first.primary_hand).config.side if first.primary_hand else "right"
        hand_sides[hand] = side
        played = MappedFrames(side)
        node: MapperNode | None = None
        graph: LockStep | None = None
        mapper_key: tuple[str, str] | None = None
        for seq in sorted(by_seq):
            info = by_seq[seq]
            previous = by_seq.get(seq - 1)
            if seq == 1:
                warm = None
            elif previous is not None and (warm := command_of(hand, previous)) is not None:
                pass
            else:
                unverifiable += 1
                continue
            recorded = command_of(hand, info)
            if recorded is None:
                unmatched += 1
                continue
            if (info.primary_hand, info.parameters_json) != mapper_key or node is None or graph is None:
                mapper_key = (info.primary_hand, info.parameters_json)
                params = resolve_parameters(None, json.loads(info.parameters_json))
                mapper = Mapper(hands.load(info.primary_hand), hands.load(hand), params)
                node = MapperNode(MapperConfig(hand, info.primary_hand, side=side), mapper=mapper)
                graph = LockStep({"recording": played, "mapper": node}, VERIFY_RATE_HZ)
            if warm is None:  # the first frame of a process: the hand at rest
                node.session.reset()
            else:
                assert previous is not None  # (the warm start is the previous frame's command)
                node.session.resume(warm, previous.lineage.source_stamp_ns)
            played.pending.append(info)
            out = graph.step()[th(hand, "command")]
            frames += 1
            per_hand[hand]["frames"] += 1
            if len(out) != 1:  # the node rejected the recorded frame: no command to compare
                mismatches += 1
                per_hand[hand]["mismatches"] += 1
                continue
            diff = float(np.abs(np.array(out[0].positions) - recorded).max())
            max_diff = max(max_diff, diff)
            if diff > tolerance:
                mismatches += 1
                per_hand[hand]["mismatches"] += 1
            elif diff != 0.0:
                rounding += 1
    return {
        "frames": frames,
        "mismatches": mismatches,
        "max_abs_diff_rad": max_diff,
        "unmatched": unmatched,
        "unverifiable": unverifiable,
        "hands": {hand: {**counts, "side": hand_sides[hand]} for hand, counts in per_hand.items()},
        "stack": {"recorded": recorded_stack or None, "current": current_stack, "same": same_stack},
        "tolerance_rad": tolerance,
        "rounding_differences": rounding,
    }
