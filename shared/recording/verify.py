"""`handmap replay FILE --verify`: re-map every recorded frame offline and compare with the recorded commands.

The mapper is a pure function of its inputs and state (parameters, workspace data, the previous command as warm
start), so replaying the frames a mapper actually mapped — in its order, under the parameters it recorded, with
its state reset where it restarted or changed parameters — must give the recorded commands bit for bit. Frames
the live mapper skipped (superseded) are not in its MappingInfo stream and are skipped here too.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from shared.hands import load_hand
from shared.mapping import Mapper, MappingSession, resolve_parameters
from shared.messages import JointCommand, MappingInfo
from shared.recording.reader import iter_recorded


def verify(path: Path) -> dict:
    infos: dict[str, list[MappingInfo]] = defaultdict(list)
    commands: dict[tuple[str, str, int, int], np.ndarray] = {}
    for record in iter_recorded(path):
        parts = record.topic.split("/")
        if len(parts) != 5 or parts[2] != "th":
            continue
        if parts[4] == "mapping":
            infos[parts[3]].append(MappingInfo.FromString(record.data))
        elif parts[4] == "command":
            c = JointCommand.FromString(record.data)
            commands[(c.hand, c.header.publisher, c.lineage.source_seq, c.lineage.source_stamp_ns)] = np.array(
                c.positions
            )
    frames = mismatches = unmatched = 0
    max_diff = 0.0
    per_hand: dict[str, dict] = {}
    for hand, stream in infos.items():
        stream.sort(key=lambda m: (m.header.publisher, m.header.stamp_ns))
        session: MappingSession | None = None
        key_state: tuple | None = None
        last_seq: dict[str, int] = {}
        hand_frames = hand_mismatches = 0
        for info in stream:
            publisher = info.header.publisher
            restarted = info.header.seq <= last_seq.get(publisher, 0)
            last_seq[publisher] = info.header.seq
            state = (publisher, info.primary_hand, info.parameters_json)
            if session is None or restarted or state != key_state:
                params = resolve_parameters(None, json.loads(info.parameters_json))
                session = MappingSession(Mapper(load_hand(info.primary_hand), load_hand(hand), params))
                key_state = state
            q = session.step(np.array(info.primary_positions)).q
            recorded = commands.get((hand, publisher, info.lineage.source_seq, info.lineage.source_stamp_ns))
            frames += 1
            hand_frames += 1
            if recorded is None:
                unmatched += 1
                continue
            diff = float(np.abs(q - recorded).max())
            max_diff = max(max_diff, diff)
            if diff != 0.0:
                mismatches += 1
                hand_mismatches += 1
        per_hand[hand] = {"frames": hand_frames, "mismatches": hand_mismatches}
    return {
        "frames": frames,
        "mismatches": mismatches,
        "max_abs_diff_rad": max_diff,
        "unmatched": unmatched,
        "hands": per_hand,
    }
