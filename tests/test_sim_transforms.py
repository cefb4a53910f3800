"""The simulator's TF tree (`HandTransforms`, in process): every link of the hand under its URDF parent, the root
under the hand frame, the fingertips as before, and the poses composing back to the simulator's."""

from __future__ import annotations

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from shared.nodes.sim import SimConfig, SimNode
from shared.wire.messages.transforms import HandTransforms, relative_poses

STAMP = 1_800_000_000_123_456_789  # [ns]


def _state(hand: str, link_poses: bool = True):
    node = SimNode(SimConfig(hand, physics_rate_hz=1000.0, state_rate_hz=100.0, link_poses=link_poses))
    q = node.hand.neutral() + 0.3 * (node.hand.upper - node.hand.neutral())  # bent: no link pose is trivial
    node.sim.reset(q)
    output = next(o for o in (node.tick(i * 1_000_000) for i in range(1, 50)) if o is not None)
    return node, output


def _compose(parent: dict, pose: dict, frame: str, root: str) -> tuple[np.ndarray, np.ndarray]:
    """`frame`'s pose in `root` by walking up the tree."""
    p, q = np.zeros((1, 3)), np.array([[0.0, 0.0, 0.0, 1.0]])
    while frame != root:
        tp, tq = pose[frame]
        # parent <- frame applied to what we have: p' = R(tq) p + tp, q' = tq * q
        inverse = tq * np.array([-1.0, -1.0, -1.0, 1.0])
        p_rel, q_rel = relative_poses(np.zeros((1, 3)), inverse, p, q)  # R(tq) p, tq * q
        p, q = p_rel + tp, q_rel
        frame = parent[frame]
    return p[0], q[0]


@pytest.mark.parametrize("hand", ["allegro", "three_finger"])
def test_the_tf_tree_holds_every_link_under_its_urdf_parent(hand: str) -> None:
    node, output = _state(hand)
    tree = HandTransforms.of(node.sim)
    msg = FrameTransforms.FromString(
        tree.build(output.tip_positions, output.tip_quaternions, output.link_positions, output.link_quaternions, STAMP)
    )
    parent = {tf.child_frame_id: tf.parent_frame_id for tf in msg.transforms}
    assert len(parent) == len(msg.transforms), "a frame with two parents"
    assert all(tf.timestamp.ToNanoseconds() == STAMP for tf in msg.transforms)
    urdf = node.hand.urdf
    assert set(parent) == {f"{hand}/{link}" for link in urdf.links}  # every link, nothing else
    tips = {f"{hand}/{f}_tip" for f in node.hand.fingers}
    assert all(parent[t] == hand for t in tips)  # the fingertip transforms as before: in the hand frame
    (root,) = set(urdf.links) - {j.child for j in urdf.joints}
    assert parent[f"{hand}/{root}"] == hand
    for joint in urdf.joints:
        child = f"{hand}/{joint.child}"
        assert parent[child] == (hand if child in tips else f"{hand}/{joint.parent}")
    # Each link's transform chain composes to the simulator's pose of it in the hand frame.
    pose = {
        tf.child_frame_id: (
            np.array([[tf.translation.x, tf.translation.y, tf.translation.z]]),
            np.array([[tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w]]),
        )
        for tf in msg.transforms
    }
    for j, link in enumerate(node.sim.link_names):
        p, q = _compose(parent, pose, f"{hand}/{link}", hand)
        np.testing.assert_allclose(p, output.link_positions[j], atol=1e-6)  # [m]; PyBullet: float32
        assert (
            abs(abs(float(q @ output.link_quaternions[j])) - 1.0) < 1e-6
        )  # same rotation (q or -q; PyBullet: float32 norms)
    for i, finger in enumerate(node.hand.fingers):
        np.testing.assert_allclose(pose[f"{hand}/{finger}_tip"][0][0], output.tip_positions[i], atol=1e-12)
    node.close()


def test_without_link_poses_the_node_computes_none() -> None:
    """The evaluation drives the node in lock-step and reads no TF: it pays for no link poses."""
    node, output = _state("three_finger", link_poses=False)
    assert output.link_positions is None and output.link_quaternions is None
    node.close()


def test_link_poses_come_at_their_own_rate_on_the_ticks_clock() -> None:
    """States at 100 Hz, link poses (the TF tree) at most 50 Hz: every other state carries them, the first one too;
    at the state rate, every state does."""
    for tf_rate, expected in ((50.0, [True, False] * 5), (100.0, [True] * 10)):
        node = SimNode(SimConfig("three_finger", state_rate_hz=100.0, link_poses=True, link_poses_rate_hz=tf_rate))
        outputs = [o for o in (node.tick(i * 1_000_000) for i in range(1, 101)) if o is not None]
        assert [o.link_positions is not None for o in outputs] == expected
        assert all((o.link_positions is None) == (o.link_quaternions is None) for o in outputs)
        node.close()
