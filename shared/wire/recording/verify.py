"""`handmap replay FILE --verify`: re-map every recorded frame offline and compare with the recorded commands.

The mapper is a pure function of its inputs and state: the PH frame, the parameters (with the workspace data
they determine) and the warm start, which is the previous command of the same mapper process. Each recorded
MappingInfo carries the frame and the parameters; the warm start is the recorded command of the frame that
process mapped just before (sequence number − 1), or none for the first frame of a process or after a change of
parameters — exactly what the live mapper used; the velocity limit's time step is the difference of the two
frames' stamps, as live. So every frame is checked on its own, bit for bit (on the numeric stack the session
was recorded on: see shared/wire/recording/stack.py), and a
recording that starts mid-session (a recorder restarted after a crash) verifies too: only frames whose
predecessor is missing cannot be checked, and are counted as such. The hands are the recording's own
(`shared/wire/recording/hands.py`), so a session with a hand given by path verifies where that folder is not.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from shared.algorithms.mapping import Mapper, resolve_parameters
from shared.wire.messages import JointCommand, MappingInfo
from shared.wire.recording.hands import RecordedHands
from shared.wire.recording.reader import iter_recorded, session_info
from shared.wire.recording.stack import versions
from shared.wire.transport.keys import th_stream

OTHER_STACK_TOLERANCE = 1e-9  # [rad] what another numeric stack's rounding may change in a command


def verify(path: Path) -> dict:
    infos: dict[tuple[str, str], dict[int, MappingInfo]] = defaultdict(dict)  # (hand, publisher) -> seq -> info
    commands: dict[tuple, np.ndarray] = {}
    for record in iter_recorded(path):
        th = th_stream(record.topic)
        if th is None:
            continue
        hand, stream = th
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
    mappers: dict[tuple[str, str, str], Mapper] = {}
    frames = mismatches = unmatched = unverifiable = 0
    max_diff = 0.0
    per_hand: dict[str, dict[str, int]] = defaultdict(lambda: {"frames": 0, "mismatches": 0})

    def command_of(hand: str, info: MappingInfo) -> np.ndarray | None:
        lin = info.lineage
        return commands.get((hand, info.header.publisher, lin.source_seq, lin.source_stamp_ns))

    for (hand, _publisher), by_seq in sorted(infos.items()):
        for seq in sorted(by_seq):
            info = by_seq[seq]
            previous = by_seq.get(seq - 1)
            if seq == 1 or (previous is not None and previous.parameters_json != info.parameters_json):
                warm = None
            elif previous is not None and (warm := command_of(hand, previous)) is not None:
                pass
            else:
                unverifiable += 1
                continue
            mapper_key = (info.primary_hand, hand, info.parameters_json)
            if mapper_key not in mappers:
                params = resolve_parameters(None, json.loads(info.parameters_json))
                mappers[mapper_key] = Mapper(hands.load(info.primary_hand), hands.load(hand), params)
            recorded = command_of(hand, info)
            if recorded is None:
                unmatched += 1
                continue
            dt = (
                None
                if warm is None or previous is None
                else (info.lineage.source_stamp_ns - previous.lineage.source_stamp_ns) / 1e9
            )
            q = mappers[mapper_key].solve(np.array(info.primary_positions), warm, dt).q
            frames += 1
            per_hand[hand]["frames"] += 1
            diff = float(np.abs(q - recorded).max())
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
        "hands": dict(per_hand),
        "stack": {"recorded": recorded_stack or None, "current": current_stack, "same": same_stack},
        "tolerance_rad": tolerance,
        "rounding_differences": rounding,
    }
