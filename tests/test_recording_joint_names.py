"""Joint names in the MCAP for tools without handmap: one `joint_names/<hand>` metadata record per hand, in the
order of the positions of its frames, commands and states; the recorder driven in process."""

from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader

from shared.hands import load_hand
from shared.messages import HandJoints, HandState, JointCommand, Stamper
from shared.nodes.recorder import RecorderNode
from shared.transport.keys import Keys

T0 = 1_800_000_000_000_000_000  # [ns]


def test_every_hand_gets_its_joint_names_once(tmp_path: Path) -> None:
    keys = Keys("v")
    node = RecorderNode(keys, tmp_path, 0.05, {})
    ph, allegro = load_hand("paradigmatic"), load_hand("allegro")
    stamper = Stamper("test")
    for i in range(3):
        t = T0 + i * 1_000_000
        for key, msg in (
            (keys.ph_joints, HandJoints(hand=ph.name, positions=ph.neutral().tolist())),
            (keys.command("allegro"), JointCommand(hand="allegro", positions=allegro.neutral().tolist())),
            (keys.state("allegro"), HandState(hand="allegro", positions=allegro.neutral().tolist())),
        ):
            stamper.stamp(msg, t)
            node.on_message(key, msg.SerializeToString(), t)
    node.close()
    with (tmp_path / "session.mcap").open("rb") as f:
        records = [m for m in make_reader(f).iter_metadata() if m.name.startswith("joint_names/")]
    by_name = {m.name: m.metadata for m in records}
    assert len(records) == len(by_name) == 2
    for kin in (ph, allegro):
        record = by_name[f"joint_names/{kin.name}"]
        assert json.loads(record["joint_names"]) == list(kin.joint_names)
        assert len(kin.joint_names) == len(kin.neutral())
