"""The tip-to-tip gaps while the PH tips touch (shared/nodes/figures/pinch.py), in process, from synthetic messages."""

from __future__ import annotations

import numpy as np

from shared.algorithms.mapping.reach import closest_approach
from shared.models.hands import load_hand
from shared.nodes.figures.pinch import TouchGaps
from shared.wire.messages import CommandReceipt, HandState


def _state(hand, q: np.ndarray, receipts: list[tuple[int, int]]) -> HandState:
    state = HandState(hand=hand.name)
    for finger, p in zip(hand.fingers, hand.tip_positions(q)):
        fs = state.fingers.add(finger=finger)
        fs.tip_position.x, fs.tip_position.y, fs.tip_position.z = (float(v) for v in p)
    for seq, stamp in receipts:
        r = CommandReceipt(command_seq=seq)
        r.lineage.source_seq, r.lineage.source_stamp_ns = seq, stamp
        state.receipts.append(r)
    return state


def test_gaps_count_only_while_the_ph_tips_touch() -> None:
    ph, th = load_hand("paradigmatic"), load_hand("allegro")
    gaps = TouchGaps(ph, th)
    ph_touch = closest_approach(ph, "index").q  # PH thumb and index tips meet
    th_apart = th.neutral()
    d_apart = float(np.linalg.norm(np.subtract(*th.tip_positions(th_apart)[[1, 0]])))
    gaps.add_mapped(1, 100, ph.neutral(), th_apart)  # PH open: not counted
    gaps.add_state(_state(th, th_apart, [(1, 100)]))
    gaps.add_mapped(2, 200, ph_touch, th_apart)
    gaps.add_state(_state(th, th_apart, [(2, 200)]))
    gaps.add_state(_state(th, th_apart, []))  # no new receipt: still following frame 2
    index = gaps.figures()["index"]
    assert index["ph_touch_frames"] == 1 and index["sim_touch_states"] == 2
    assert abs(index["gap_command_mm_min"] - d_apart * 1e3) < 1e-6
    assert abs(index["gap_sim_mm_max"] - d_apart * 1e3) < 1e-3
    assert gaps.figures()["ring"]["ph_touch_frames"] == 0 and gaps.figures()["ring"]["gap_sim_mm_min"] is None
