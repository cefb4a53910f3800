"""The primary hand's TF tree (`PHTransforms`, in process): every PH link `ph/<link>` under its URDF parent, the
root and the fingertips under `ph`, the poses composing back to the PH's kinematics, its link poses the same as a
simulator's of the same hand (one convention for both trees), at most 50 Hz of the frames."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from scipy.spatial.transform import Rotation

from shared.core.rotations import quat_from_matrix
from shared.models.hands import load_hand
from shared.models.hands.kinematics import LinkPoses
from shared.nodes.source import PH_FRAME, PHTransforms, SourceConfig, SourceNode
from shared.wire.messages import HandJoints, Stamper
from shared.wire.messages.transforms import relative_poses
from shared.wire.transport.keys import Keys

STAMP = 1_800_000_000_000_000_000  # [ns]


def _bent(hand):
    return hand.neutral() + 0.3 * (hand.upper - hand.neutral())  # no link pose is trivial


def _frame(hand, q, stamp_ns: int) -> HandJoints:
    frame = HandJoints(hand=hand.name, positions=np.asarray(q).tolist())
    Stamper("test").stamp(frame, stamp_ns)
    return frame


def _tree(payload: bytes) -> tuple[dict[str, str], dict[str, tuple[np.ndarray, np.ndarray]]]:
    msg = FrameTransforms.FromString(payload)
    parent = {tf.child_frame_id: tf.parent_frame_id for tf in msg.transforms}
    assert len(parent) == len(msg.transforms), "a frame with two parents"
    pose = {
        tf.child_frame_id: (
            np.array([[tf.translation.x, tf.translation.y, tf.translation.z]]),
            np.array([[tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w]]),
        )
        for tf in msg.transforms
    }
    return parent, pose


def _in_root(parent: dict, pose: dict, frame: str, root: str) -> tuple[np.ndarray, np.ndarray]:
    """`frame`'s pose in `root`, walking up the tree (a frame that does not chain to `root` raises KeyError)."""
    p, q = np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0, 1.0]])
    for _ in range(len(parent) + 1):
        if frame == root:
            return p[0], q[0]
        tp, tq = pose[frame]
        p_rel, q_rel = relative_poses(np.zeros((1, 3)), tq * np.array([-1.0, -1.0, -1.0, 1.0]), p, q)
        p, q = p_rel + tp, q_rel  # parent <- frame: R(tq) p + tp, tq * q
        frame = parent[frame]
    raise AssertionError(f"{frame}: a loop in the tree")


def test_the_ph_tree_holds_every_link_and_composes_to_the_kinematics() -> None:
    hand = load_hand("paradigmatic")
    q = _bent(hand)
    payload = PHTransforms(hand).build(_frame(hand, q, STAMP))
    assert payload is not None
    parent, pose = _tree(payload)
    assert all(tf.timestamp.ToNanoseconds() == STAMP for tf in FrameTransforms.FromString(payload).transforms)
    assert set(parent) == {f"{PH_FRAME}/{link}" for link in hand.urdf.links}  # every link, nothing else
    tips = {f"{PH_FRAME}/{f}_tip" for f in hand.fingers}
    assert parent[f"{PH_FRAME}/{hand.urdf.root_link}"] == PH_FRAME
    for joint in hand.urdf.joints:
        child = f"{PH_FRAME}/{joint.child}"
        assert parent[child] == (PH_FRAME if child in tips else f"{PH_FRAME}/{joint.parent}")
    # Every frame chains to the root `ph`, the hand frame, where the kinematics place it.
    poses = hand.forward(q)
    for i, finger in enumerate(hand.fingers):
        p, r = _in_root(parent, pose, f"{PH_FRAME}/{finger}_tip", PH_FRAME)
        np.testing.assert_allclose(p, poses.tip_position[i], atol=1e-12)
        np.testing.assert_allclose(Rotation.from_quat(r).as_matrix(), poses.tip_rotation[i], atol=1e-12)
    links = LinkPoses(hand)
    _, _, link_p, link_q = links(q)
    for j, link in enumerate(links.link_names):
        p, r = _in_root(parent, pose, f"{PH_FRAME}/{link}", PH_FRAME)
        np.testing.assert_allclose(p, link_p[j], atol=1e-12)
        assert abs(abs(float(r @ link_q[j])) - 1.0) < 1e-12


@pytest.mark.parametrize("name", ["allegro", "three_finger"])
def test_kinematic_link_poses_are_the_simulators(name: str) -> None:
    """The PH's tree comes from Pinocchio, a target hand's from PyBullet: the same hand in the same pose has the
    same link frames both ways, so the two trees mean the same."""
    from shared.algorithms.simulation import SimulatedHand, SimulationSettings

    hand = load_hand(name)
    q = _bent(hand)
    sim = SimulatedHand(hand, SimulationSettings())
    try:
        sim.reset(q)
        sim_p, sim_q = sim.link_poses()
        sim_tip_p, sim_tip_q = sim.tip_poses()
        links = LinkPoses(hand)
        tip_p, tip_q, link_p, link_q = links(q)
        assert links.root_link == sim.root_link and set(links.link_names) == set(sim.link_names)
        np.testing.assert_allclose(links.root_pose[0], sim.root_pose[0], atol=1e-9)
        assert abs(abs(float(np.dot(links.root_pose[1], sim.root_pose[1]))) - 1.0) < 1e-9
        at = {link: j for j, link in enumerate(sim.link_names)}
        for j, link in enumerate(links.link_names):
            k = at[link]
            assert (
                links.link_parents[j] < 0
                or links.link_names[links.link_parents[j]] == sim.link_names[sim.link_parents[k]]
            ), link
            np.testing.assert_allclose(link_p[j], sim_p[k], atol=1e-6)  # [m]; PyBullet: float32
            assert abs(abs(float(link_q[j] @ sim_q[k])) - 1.0) < 1e-6, link
        np.testing.assert_allclose(tip_p, sim_tip_p, atol=1e-6)
        assert np.all(np.abs(np.abs(np.sum(tip_q * sim_tip_q, axis=1)) - 1.0) < 1e-6)
    finally:
        sim.close()


@pytest.mark.parametrize(("rate_hz", "every"), [(1000.0, 20), (500.0, 10), (100.0, 2), (30.0, 1)])
def test_at_most_50_hz_of_the_frames(rate_hz: float, every: int) -> None:
    node = SourceNode(SourceConfig(rate_hz=rate_hz))
    transforms = PHTransforms(node.hand)
    period_ns = round(1e9 / rate_hz)
    built = []
    for i in range(300):
        frame = node.tick()
        Stamper("source").stamp(frame, STAMP + i * period_ns)
        if transforms.build(frame) is not None:
            built.append(i)
    assert built == list(range(0, 300, every))
    assert transforms.published == len(built)


def test_the_schedule_restarts_after_a_pause_and_a_clock_stepped_back() -> None:
    transforms = PHTransforms(load_hand("paradigmatic"), rate_hz=100.0)
    ms = 1_000_000
    due = [transforms.due(STAMP + t * ms) for t in (0, 5, 10, 13, 20, 5000, 5004, 5010, 100, 104, 110)]
    assert due == [True, False, True, False, True, True, False, True, True, False, True]


def test_frames_of_another_hand_get_no_tree() -> None:
    transforms = PHTransforms(load_hand("paradigmatic"))
    other = load_hand("three_finger")
    assert transforms.build(_frame(other, other.neutral(), STAMP)) is None
    assert transforms.published == 0


def test_the_ph_tf_key_carries_frame_transforms() -> None:
    keys = Keys("s1")
    assert keys.ph_tf == "handmap/s1/ph/tf"
    assert keys.message_type(keys.ph_tf) is FrameTransforms


def test_quaternions_of_rotation_matrices() -> None:
    rotations = Rotation.random(500, random_state=1)
    half_turns = Rotation.from_rotvec(np.pi * np.vstack([np.eye(3), np.ones((1, 3)) / np.sqrt(3)]))
    for r in (rotations, half_turns, Rotation.identity(1)):
        q = quat_from_matrix(r.as_matrix())
        np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(np.abs(np.sum(q * r.as_quat(), axis=1)), 1.0, atol=1e-12)  # q or -q


@pytest.mark.parametrize("stamp_ns", [0, 999, STAMP, STAMP + 123_456_789])
def test_the_tree_bytes_parse_to_the_message_protobuf_would_write(stamp_ns: int) -> None:
    """`HandTransforms` writes the wire bytes itself: they parse to the message protobuf builds field by field from
    the same ids, stamp and numbers (the numbers' values are checked by composing the tree, above)."""
    hand = load_hand("paradigmatic")
    transforms = PHTransforms(hand)
    poses = transforms.poses(_bent(hand))
    payload = transforms.tree.build(*poses, stamp_ns)
    parsed = FrameTransforms.FromString(payload)
    reference = FrameTransforms()
    for tf in parsed.transforms:
        ref = reference.transforms.add(parent_frame_id=tf.parent_frame_id, child_frame_id=tf.child_frame_id)
        ref.timestamp.FromNanoseconds(stamp_ns)
        ref.translation.CopyFrom(tf.translation)
        ref.rotation.CopyFrom(tf.rotation)
    assert parsed == reference
    assert FrameTransforms.FromString(reference.SerializeToString()) == parsed
    assert [(tf.parent_frame_id, tf.child_frame_id) for tf in parsed.transforms] == list(transforms.tree.frames)
    values = np.array([[*_xyz(tf.translation), *_xyz(tf.rotation), tf.rotation.w] for tf in parsed.transforms])
    assert np.all(np.isfinite(values)) and np.allclose(np.linalg.norm(values[:, 3:], axis=1), 1.0)


def _xyz(v) -> tuple[float, float, float]:
    return v.x, v.y, v.z
