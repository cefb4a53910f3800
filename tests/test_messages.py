"""Messages: every type round-trips through bytes; decoding refuses what it must; the generated code is current."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf import descriptor_pb2

from shared.core.errors import MessageError
from shared.models.hands import load_hand
from shared.wire.messages import (
    MAX_PAYLOAD_BYTES,
    SCHEMA_VERSION,
    Control,
    HandJoints,
    HandKeypoints,
    HandState,
    JointCommand,
    KeypointFit,
    MappingInfo,
    Stamper,
    decode,
    file_descriptor_set,
)
from shared.wire.messages.checks import PHYSICAL_MARGIN, FrameCheck
from shared.wire.transport.keys import STREAM_TYPES, Keys

ROOT = Path(__file__).resolve().parents[1]


def samples() -> list:
    frame = HandJoints(hand="paradigmatic", positions=[0.1] * 20, scenario="tip_to_tip", scenario_time_s=1.25)
    command = JointCommand(hand="allegro", positions=[0.2] * 16)
    command.lineage.source_seq, command.lineage.source_stamp_ns = 7, 123
    info = MappingInfo(hand="allegro", mode="workspace", ik_iterations=3, converged=True, compute_ns=9000)
    finger = info.fingers.add(finger="index", k=0.5, position_residual_m=1e-4)
    finger.target.x = 0.05
    state = HandState(hand="allegro", positions=[0.3] * 16, physics_steps=10, sim_time_s=0.01)
    tip = state.fingers.add(finger="thumb", touching=["index", "sphere"], normal_force_n=0.4)
    tip.tip_orientation.w = 1.0
    state.receipts.add(command_seq=3, command_stamp_ns=5, received_ns=6).lineage.source_seq = 2
    control = Control(action=Control.SET_PARAMETERS, parameters_json='{"r_in": 0.02}', hand="allegro")
    fitted = HandJoints(hand="paradigmatic", positions=[0.1] * 20, scenario="keypoints")
    fitted.lineage.source_seq, fitted.lineage.source_stamp_ns = 4, 456
    keypoints = HandKeypoints(
        side="left", layout="mediapipe21", positions_m=[0.01] * 63, confidence=[0.9] * 21, capture_stamp_ns=455
    )
    fit = KeypointFit(input="video", fit_us=120.5, keypoints_m=[0.02] * 63, fitted_m=[0.021] * 63)
    fit.residual_m.extend([0.001] * 21)
    fit.human_distance_m.extend([0.03] * 4)
    fit.ph_distance_m.extend([0.02] * 4)
    fit.lineage.CopyFrom(fitted.lineage)
    return [frame, command, info, state, control, fitted, keypoints, fit]


@pytest.mark.parametrize("message", samples(), ids=lambda m: m.DESCRIPTOR.name)
def test_every_message_round_trips(message) -> None:
    stamper = Stamper("test")
    stamp = stamper.stamp(message)
    decoded = decode(message.SerializeToString(), type(message))
    assert decoded == message
    assert decoded.header.schema_version == SCHEMA_VERSION
    assert decoded.header.seq == 1 and decoded.header.stamp_ns == stamp
    assert decoded.header.message_type == message.DESCRIPTOR.full_name


def test_the_keypoint_fields_leave_old_messages_as_they_were() -> None:
    """HandJoints gained an optional lineage: a frame without one is the same bytes as before, same version."""
    frame = HandJoints(hand="paradigmatic", positions=[0.1] * 20)
    Stamper("glove").stamp(frame)
    decoded = decode(frame.SerializeToString(), HandJoints)
    assert not decoded.HasField("lineage") and decoded.header.schema_version == SCHEMA_VERSION == 1


def test_sequence_numbers_count_per_publisher() -> None:
    stamper = Stamper("source")
    seqs = []
    for _ in range(3):
        m = HandJoints(hand="paradigmatic")
        stamper.stamp(m)
        seqs.append(m.header.seq)
    assert seqs == [1, 2, 3]


def test_wrong_schema_version_is_rejected() -> None:
    m = JointCommand(hand="allegro", positions=[0.0] * 16)
    Stamper("x").stamp(m)
    m.header.schema_version = SCHEMA_VERSION + 1
    with pytest.raises(MessageError, match="schema version") as err:
        decode(m.SerializeToString(), JointCommand)
    assert err.value.reason == "schema_version"


def test_wrong_message_type_is_rejected() -> None:
    m = JointCommand(hand="allegro", positions=[0.0] * 16)
    Stamper("x").stamp(m)
    with pytest.raises(MessageError, match=r"expected handmap\.HandJoints, got .*JointCommand") as err:
        decode(m.SerializeToString(), HandJoints)
    assert err.value.reason == "wrong_type"


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (b"", "wrong_type"),
        (b"\xff\xff\xff", "undecodable"),
        (bytes(MAX_PAYLOAD_BYTES + 1), "oversized"),
    ],
    ids=["empty", "garbage", "oversized"],
)
def test_bad_payloads_are_rejected_with_a_reason(payload: bytes, reason: str) -> None:
    with pytest.raises(MessageError) as err:
        decode(payload, HandJoints)
    assert err.value.reason == reason


def test_truncated_payload_is_rejected() -> None:
    m = HandJoints(hand="paradigmatic", positions=[0.1] * 20)
    Stamper("x").stamp(m)
    data = m.SerializeToString()
    with pytest.raises(MessageError) as err:
        decode(data[: len(data) - 5], HandJoints)
    assert err.value.reason in ("undecodable", "wrong_type")


def test_file_descriptor_set_describes_the_message() -> None:
    fds = descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set(HandState))
    names = {f"{f.package}.{m.name}" for f in fds.file for m in f.message_type}
    assert "handmap.HandState" in names and "handmap.CommandReceipt" in names
    fds = descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set(FrameTransforms))
    assert any(f.package == "foxglove" for f in fds.file)


def test_every_key_has_its_message_type() -> None:
    keys = Keys("s1")
    assert keys.message_type(keys.ph_joints) is HandJoints
    assert keys.message_type(keys.control) is Control
    for stream, kind in STREAM_TYPES.items():
        assert keys.message_type(f"handmap/s1/th/allegro/{stream}") is kind
    assert keys.message_type(keys.ph_keypoints) is HandKeypoints
    assert keys.message_type(keys.ph_fit) is KeypointFit
    assert keys.message_type("handmap/s1/ph/other") is None
    assert keys.message_type(keys.alive("mapper-allegro")) is None
    assert keys.message_type("handmap/other/ph/joints") is None


def test_generated_code_is_current(tmp_path: Path) -> None:
    spec = importlib.util.spec_from_file_location("generate_messages", ROOT / "tools" / "generate_messages.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.generate(tmp_path)
    for name in ("handmap_pb2.py", "handmap_pb2.pyi"):
        fresh = (tmp_path / name).read_text()
        committed = (ROOT / "shared" / "wire" / "messages" / name).read_text()
        assert fresh == committed, f"shared/wire/messages/{name} is stale: run python tools/generate_messages.py"


def test_frame_check_passes_clamps_and_refuses_joint_values() -> None:
    hand = load_hand("paradigmatic")
    check = FrameCheck(hand)
    stamper = Stamper("source")

    def frame(q) -> HandJoints:
        message = HandJoints(hand=hand.name, positions=list(q))
        stamper.stamp(message)
        return message

    inside = hand.mid_range()
    assert np.array_equal(check.check(frame(inside)), inside)
    # Within the physical margin beyond a limit: a sensor's overshoot, clamped onto the limit.
    over = inside.copy()
    over[3] = hand.upper[3] + PHYSICAL_MARGIN / 2
    assert check.check(frame(over))[3] == hand.upper[3]
    refused = {
        "out_of_range": np.where(np.arange(hand.nq) == 5, hand.lower - 2 * PHYSICAL_MARGIN, inside),
        "nonfinite": np.where(np.arange(hand.nq) == 0, np.nan, inside),
        "joint_count": inside[:-1],
    }
    for reason, q in refused.items():
        with pytest.raises(MessageError) as error:
            check.check(frame(q))
        assert error.value.reason == reason, (reason, str(error.value))
