"""Joint names in the MCAP for tools without handmap: one `joint_names/<hand>` metadata record per hand, in the
order of the positions of its frames, commands and states; the recorder driven in process."""

from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader

from shared.models.hands import load_hand
from shared.nodes.recorder import RecorderNode
from shared.wire.messages import Control, HandJoints, HandState, JointCommand, Stamper
from shared.wire.transport.keys import Keys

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


def test_the_recording_starts_at_the_first_control_or_primary_hand_message(tmp_path: Path) -> None:
    """A simulator's idle states and the services' status before the START are the paused lead-in: counted, not
    written; from the START on, everything is."""
    keys = Keys("v")
    node = RecorderNode(keys, tmp_path, 0.05, {})
    stamper = Stamper("test")
    allegro = load_hand("allegro")

    def send(key: str, msg) -> None:
        stamper.stamp(msg, T0)
        node.on_message(key, msg.SerializeToString(), T0)

    for _ in range(5):
        send(keys.state("allegro"), HandState(hand="allegro", positions=allegro.neutral().tolist()))
    send(keys.control, Control(action=Control.START))
    send(keys.state("allegro"), HandState(hand="allegro", positions=allegro.neutral().tolist()))
    summary = node.close()
    assert summary["lead_in_skipped"] == 5 and summary["messages"] == 2
    with (tmp_path / "session.mcap").open("rb") as f:
        topics = [channel.topic for _, channel, _ in make_reader(f).iter_messages()]
    assert topics == [keys.control, keys.state("allegro")]
