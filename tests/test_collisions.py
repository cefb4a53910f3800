"""Self-collision: the hands' collision models and the mapper's collision step, in process and deterministic.

- the distance kernels against brute force (capsule–capsule, box–capsule, inside and out);
- a pose that puts two fingers through each other is cleared to the margin and no further; a pose that collides
  with nothing comes back as the same array, and the mapper's command with the step is the command without it;
- a URDF whose collision shapes are meshes alone (the Shadow hand's, stripped of its primitives) gets a model
  whose shapes contain every vertex; a hand with links touching at the zero pose warns once and leaves them out,
  and so does one with links two apart that one joint between them brings into contact;
- a joint-mapped finger pushed aside by another gives way as far as the velocity box lets it;
- a person's little pinch on the Shadow hand (the keypoint clip) closes with the step as far as without it.

The pinch with the step on is `tests/test_mapper_contact.py` (every built-in hand, the mapper's defaults).
"""

from __future__ import annotations

import json
import logging
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from shared.algorithms.mapping import Mapper, collision_kernel, resolve_parameters
from shared.algorithms.mapping.collisions import CollisionStep
from shared.models.hands import HandKinematics, builtin_hands_dir, load_hand, load_hand_config
from shared.models.hands import collision_kernel as ck
from shared.models.hands.collision import ZERO_POSE_CONTACT, build_collision_model
from shared.models.hands.propose import propose, write_folder
from shared.models.hands.tree_kernel import forward
from shared.models.hands.urdf_tree import geometry_points, read_tree
from shared.models.human.motions import contact_pose

SHADOW = Path(__file__).parent / "data" / "hands" / "shadow_hand" / "shadow_hand_right.urdf"
TARGETS = ["three_finger", "allegro", "dlr_hit2", "ubhand4"]
MARGIN = 0.001  # [m] the mapping's default collision_margin
NO_FURTHER = 2e-5  # [m] cleared "to the margin and no further": the step stops at the first round that clears


def checked_distances(step: CollisionStep, q: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(P,) [m] the signed distance of every pair the step checks at q (a pinch's pair dropped where k > 0)."""
    joints, arrays = step.tree.joints, step.model.arrays
    o_rot, o_pos = np.empty((len(joints.parent), 3, 3)), np.empty((len(joints.parent), 3))
    forward(*joints, np.ascontiguousarray(q, dtype=float), o_rot, o_pos)
    d = np.empty(len(arrays.pairs))
    ck.pair_distances(*arrays[:6], arrays.pairs, o_rot, o_pos, d)
    keep = np.array([f < 0 or k[f] <= 0 for f in arrays.pair_pinch], dtype=bool)
    return d[keep]


def _segment_points(a: np.ndarray, b: np.ndarray, n: int = 4001) -> np.ndarray:
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def test_distance_kernels_against_brute_force() -> None:
    rng = np.random.default_rng(3)
    eye = np.eye(3)
    for _ in range(40):
        # two capsules on the universe joint (identity frames): the kernel against dense points on both axes
        seg = rng.uniform(-0.03, 0.03, (2, 2, 3))
        radius = rng.uniform(0.002, 0.01, 2)
        kind, joint = np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int64)
        rot, half = np.stack([eye, eye]), np.zeros((2, 3))
        o_rot, o_pos = eye[None].copy(), np.zeros((1, 3))
        pa, pb, n = np.empty(3), np.empty(3), np.empty(3)
        d = ck.pair_distance(kind, joint, seg, radius, rot, half, o_rot, o_pos, 0, 1, pa, pb, n)
        a_pts, b_pts = _segment_points(*seg[0], 801), _segment_points(*seg[1], 801)
        brute = np.sqrt(((a_pts[:, None] - b_pts[None]) ** 2).sum(-1)).min() - radius.sum()
        assert d == pytest.approx(brute, abs=1e-4)
        assert np.linalg.norm(n) == pytest.approx(1.0)
        # a box (turned, off-centre) and a capsule: the signed distance of the box along the capsule's axis
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        box_half = rng.uniform(0.005, 0.03, 3)
        centre = rng.uniform(-0.01, 0.01, 3)
        seg2 = np.stack([np.stack([centre, centre]), seg[1]])
        kind2 = np.array([ck.BOX, ck.CAPSULE], dtype=np.int64)
        rot2, half2 = np.stack([q, eye]), np.stack([box_half, np.zeros(3)])
        radius2 = np.array([0.0, radius[1]])
        d = ck.pair_distance(kind2, joint, seg2, radius2, rot2, half2, o_rot, o_pos, 0, 1, pa, pb, n)
        local = (b_pts - centre) @ q
        excess = np.abs(local) - box_half
        outside = np.linalg.norm(np.maximum(excess, 0.0), axis=1)
        sdf = np.where(outside > 0, outside, excess.max(axis=1))
        assert d == pytest.approx(sdf.min() - radius[1], abs=1e-4)


def _crossed_pose(hand: HandKinematics, step: CollisionStep) -> np.ndarray:
    """The deepest index–middle overlap among the abductions at their limits, the fingers half flexed."""
    index, middle = hand.finger_joint_index["index"], hand.finger_joint_index["middle"]
    best, best_d = hand.neutral(), np.inf
    for a in (hand.lower, hand.upper):
        for b in (hand.lower, hand.upper):
            q = hand.mid_range().copy()
            q[index[0]], q[middle[0]] = a[index[0]], b[middle[0]]
            d = checked_distances(step, q, np.zeros(len(hand.fingers))).min()
            if d < best_d:
                best, best_d = q, d
    return best


def test_crossed_fingers_are_cleared_to_the_margin_and_no_further() -> None:
    hand = load_hand("allegro")
    step = CollisionStep(hand, MARGIN)
    q = _crossed_pose(hand, step)
    k = np.zeros(len(hand.fingers))
    assert checked_distances(step, q, k).min() < -0.002, "the pose does not put the fingers through each other"
    cleared = step(q, k, hand.lower, hand.upper)
    assert step.last_rounds > 0 and cleared is not q
    d = checked_distances(step, cleared, k)
    assert MARGIN - 1e-6 <= d.min() <= MARGIN + NO_FURTHER, f"closest pair {d.min() * 1e3:.4f} mm"
    assert np.all((cleared >= hand.lower) & (cleared <= hand.upper))
    # the smallest change: only the two fingers that overlapped move
    moved = np.flatnonzero(cleared != q)
    fingers = np.concatenate([hand.finger_joint_index["index"], hand.finger_joint_index["middle"]])
    assert set(moved) <= set(fingers.tolist())
    assert np.array_equal(step(q, k, hand.lower, hand.upper), cleared)  # deterministic


@pytest.mark.parametrize("name", TARGETS)
def test_a_collision_free_command_is_returned_unchanged(name: str) -> None:
    hand = load_hand(name)
    step = CollisionStep(hand, MARGIN)
    q = hand.neutral()
    k = np.zeros(len(hand.fingers))
    assert checked_distances(step, q, k).min() >= MARGIN
    assert step(q, k, hand.lower, hand.upper) is q and step.last_rounds == 0


def test_the_mapper_with_the_step_maps_a_free_frame_as_without_it() -> None:
    ph, th = load_hand("paradigmatic"), load_hand("allegro")
    on = Mapper(ph, th, resolve_parameters(th.config.mapping, {"mode": "joint"}))
    off = Mapper(ph, th, resolve_parameters(th.config.mapping, {"mode": "joint", "collision_avoidance": False}))
    q_ph = ph.neutral()
    a, b = on.solve(q_ph).q, off.solve(q_ph).q
    assert on.collisions is not None and on.collisions.last_rounds == 0
    assert a.tobytes() == b.tobytes()


def test_the_step_stays_inside_the_velocity_box() -> None:
    ph, th = load_hand("paradigmatic"), load_hand("allegro")
    mapper = Mapper(ph, th, resolve_parameters(th.config.mapping, {"mode": "joint"}))
    assert mapper.collisions is not None
    crossed = _crossed_pose(th, mapper.collisions)
    # a warm start at the crossed pose's joint map: the previous command, the velocity box around it
    free = mapper.solve(ph.neutral()).q
    dt = 0.002
    q = mapper.solve(ph.neutral(), free, dt).q
    assert np.array_equal(q, free)
    step = mapper.params.max_joint_velocity * dt
    lower, upper = np.maximum(th.lower, crossed - step), np.minimum(th.upper, crossed + step)
    cleared = mapper.collisions(crossed, np.zeros(len(th.fingers)), lower, upper)
    assert np.all((cleared >= lower - 1e-15) & (cleared <= upper + 1e-15))


def _mesh_only_shadow(tmp_path: Path) -> Path:
    folder = write_folder(propose(SHADOW), tmp_path / "shadow")
    urdf = folder / "hand.urdf"
    tree = ET.parse(urdf)
    for link in tree.getroot().findall("link"):
        for c in link.findall("collision"):
            g = c.find("geometry")
            if g is None or g.find("mesh") is None:
                link.remove(c)
    tree.write(urdf)
    return folder


def test_a_urdf_with_mesh_collisions_only_gets_a_model_containing_its_vertices(tmp_path: Path) -> None:
    hand = HandKinematics(load_hand_config(_mesh_only_shadow(tmp_path)))
    model = build_collision_model(hand)
    assert model.shapes and all(s.source.startswith("mesh ") for s in model.shapes)
    assert model.link_pairs and not model.unread
    assert {s.finger for s in model.shapes} >= {"thumb", "index", "middle", "ring", "little"}
    urdf = read_tree(hand.config.urdf)
    for s in model.shapes:
        assert s.outside < 1e-12 and 1.0 <= s.volume_ratio < 4.0, (s.link, s.volume_ratio)  # 0 but rounding
    # every vertex inside its link's primitives (joint frame), checked independently of the fit's own figure
    for name, link in urdf.links.items():
        shapes = [s for s in model.shapes if s.link == name]
        if not shapes:
            continue
        frame = hand.model.frames[hand.model.getFrameId(name)]
        h = frame.placement.homogeneous
        points = np.vstack([geometry_points(g) for g in link.collisions]) @ h[:3, :3].T + h[:3, 3]
        inside = np.zeros(len(points), dtype=bool)
        for s in shapes:
            if s.kind == ck.BOX:
                local = (points - s.ends[0]) @ s.rotation
                inside |= np.all(np.abs(local) <= s.half + 1e-9, axis=1)
            else:
                d = s.ends[1] - s.ends[0]
                t = np.clip((points - s.ends[0]) @ d / max(d @ d, 1e-30), 0, 1)
                inside |= np.linalg.norm(points - s.ends[0] - t[:, None] * d, axis=1) <= s.radius + 1e-9
        assert inside.all(), name
    # and the mapper runs on it with the step
    step = CollisionStep(hand, MARGIN, model)
    q = hand.neutral()
    assert step(q, np.zeros(len(hand.fingers)), hand.lower, hand.upper) is q


def test_a_pair_touching_at_the_zero_pose_is_left_out_with_one_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    # three_finger's two finger bases overlap at the zero pose: a copy, so that this process has not warned yet
    folder = tmp_path / "three_finger"
    shutil.copytree(builtin_hands_dir() / "three_finger", folder)
    hand = HandKinematics(load_hand_config(folder))
    with caplog.at_level(logging.WARNING, logger="shared.models.hands.collision"):
        first = build_collision_model(hand)
        second = build_collision_model(hand)
    said = [r.getMessage() for r in caplog.records if "touch at the zero pose" in r.getMessage()]
    assert len(said) == 1 and "index_link1–middle_link1" in said[0], said
    for model in (first, second):
        assert [(a, b) for a, b, _ in model.excluded] == [("index_link1", "middle_link1")]
        assert ("index_link1", "middle_link1") not in {(a, b) for a, b, _ in model.link_pairs}


def test_a_pair_two_links_apart_that_one_joint_brings_into_contact_is_left_out_with_one_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The Shadow hand's little knuckle sits on the metacarpal that LFJ5 turns in the palm: the model's palm boxes
    and knuckle capsule meet (−0.3 mm) halfway through LFJ5's range, the rest of the hand at the zero pose. Kept,
    that pair is a wall the correction never crosses (the little finger did not cup towards the thumb: a person's
    thumb–little pinch 12 mm open, 1 mm without the step)."""
    hand = HandKinematics(load_hand_config(write_folder(propose(SHADOW), tmp_path / "shadow")))
    with caplog.at_level(logging.WARNING, logger="shared.models.hands.collision"):
        first = build_collision_model(hand)
        second = build_collision_model(hand)
    said = [r.getMessage() for r in caplog.records if "two links apart" in r.getMessage()]
    assert len(said) == 1 and "palm–lfknuckle (LFJ5" in said[0], said
    for model in (first, second):
        assert [(a, b, j) for a, b, j, _ in model.excluded_by_joint] == [("palm", "lfknuckle", "LFJ5")]
        assert model.excluded_by_joint[0][3] < ZERO_POSE_CONTACT
        assert ("palm", "lfknuckle") not in {(a, b) for a, b, _ in first.link_pairs}
    assert first.describe()["excluded_by_joint"] == ["palm–lfknuckle (LFJ5: -0.3 mm)"]
    # the metacarpal now moves through its range, the rest of the hand at the zero pose, uncorrected
    step = CollisionStep(hand, MARGIN, first)
    lfj5 = hand.joint_names.index("LFJ5")
    k = np.zeros(len(hand.fingers))
    for value in np.linspace(hand.lower[lfj5], hand.upper[lfj5], 17):
        q = hand.neutral().copy()
        q[lfj5] = value
        assert step(q, k, hand.lower, hand.upper) is q


def test_a_pair_two_links_apart_kept_where_no_joint_between_them_brings_it_into_contact() -> None:
    """The rule is a joint's own range bringing the pair into contact, not the pair being two links apart:
    allegro's palm–finger pairs two links apart (the middle phalanges, over the proximal ones) stay in its model."""
    model = build_collision_model(load_hand("allegro"))
    assert model.excluded_by_joint == ()
    kept = {(a, b) for a, b, _ in model.link_pairs}
    assert {("palm", "index_link3"), ("palm", "middle_link3"), ("palm", "ring_link3")} <= kept


def test_a_joint_mapped_finger_pushed_aside_gives_way_past_the_iks_trust_region() -> None:
    """Two joint-mapped fingers (k = 0), the previous command 2 mm apart, the input 13 mm through each other: with
    the joint-mapped joints held to the IK's trust region on the far side (1 mrad here), the finger pushed aside
    cannot give way and the other is held back; with the velocity box alone (`mapped_trust` inf, what the mapper
    passes where frames carry time) the change is the smallest one again."""
    hand = load_hand("allegro")
    step = CollisionStep(hand, MARGIN)
    k = np.zeros(len(hand.fingers))
    crossed, zero = _crossed_pose(hand, step), hand.neutral()
    previous, q = zero + 0.4 * (crossed - zero), zero + 0.5 * (crossed - zero)
    assert checked_distances(step, previous, k).min() >= MARGIN and checked_distances(step, q, k).min() < -0.01
    trust = 1e-3
    free = step(q, k, hand.lower, hand.upper)
    held = step(q, k, hand.lower, hand.upper, previous, trust, trust)
    given = step(q, k, hand.lower, hand.upper, previous, trust, np.inf)
    for out in (held, given):
        assert step.last_rounds != 0 and checked_distances(step, out, k).min() >= MARGIN - 1e-6

    def beyond_trust(out: np.ndarray) -> float:
        """[rad] how far a joint went past the box of the trust region (or of the input, where it is further)"""
        return float(np.maximum(out - np.maximum(q, previous + trust), np.minimum(q, previous - trust) - out).max())

    assert beyond_trust(held) <= 0.0 < 0.01 < beyond_trust(given)
    assert np.abs(given - free).max() < 0.5 * np.abs(held - free).max()


def test_what_the_one_joint_rule_leaves_out_and_the_urdfs_shapes_there(tmp_path: Path) -> None:
    """The pairs left out by one joint's range, per hand, and the least distance of their URDF shapes (PyBullet's,
    exact) as that joint alone moves through its range: the Shadow hand's knuckle clears the palm (the primitives
    lack its clearance); dlr_hit2's and ubhand4's thumb links meet it in the URDF too. No other built-in hand has
    such a pair."""
    from shared.apps.bench.collisions import ExactPairs

    shadow = HandKinematics(load_hand_config(write_folder(propose(SHADOW), tmp_path / "shadow")))
    expected = {
        "shadow_right": (("palm", "lfknuckle", "LFJ5"), 0.003, 0.005),
        "dlr_hit2": (("palm", "thumb_link3", "thumb_mcp"), -0.007, -0.005),
        "ubhand4": (("palm", "thumb_link2", "thumb_cmc_flex"), -0.004, -0.002),
    }
    hands = [shadow, *(load_hand(p.name) for p in sorted(builtin_hands_dir().iterdir()) if (p / "hand.toml").is_file())]
    for hand in hands:
        left_out = [(a, b, j) for a, b, j, _ in build_collision_model(hand).excluded_by_joint]
        if hand.name not in expected:
            assert left_out == [], hand.name
            continue
        pair, low, high = expected[hand.name]
        assert left_out == [pair], hand.name
        exact = ExactPairs(hand, [(pair[0], pair[1], -1)])
        try:
            c, least = hand.joint_names.index(pair[2]), np.inf
            for value in np.linspace(hand.lower[c], hand.upper[c], 65):
                q = hand.neutral().copy()
                q[c] = value
                least = min(least, float(exact.distances(q, np.zeros(len(hand.fingers)))[0]))
        finally:
            exact.close()
        assert low < least < high, (hand.name, least)


@pytest.mark.slow
def test_bench_collisions_measures_the_urdf_with_and_without_the_step() -> None:
    from shared.apps.bench.collisions import run

    out = run(["allegro"], ["random"], rate=25.0)
    row = out["hands"]["allegro"]["random"]
    assert row["frames"] == 500
    assert row["without"]["deeper_percent"]["any"] > 5.0  # the random motion crosses allegro's fingers
    assert row["step"]["deeper_percent"]["any"] == 0.0
    assert 0.0 < row["step"]["changed_percent"] < 100.0
    assert out["hands"]["allegro"]["model"]["pairs"] > 0


def test_a_pinch_past_a_finger_in_the_way_is_cleared_not_held_at_the_previous_command(tmp_path: Path) -> None:
    """A person's thumb–little pinch on the Shadow hand with the ring in the way (frame 466 of the keypoint
    recording): the rounds' metric solves, whose bounds are dense rows, need more than 200 sweeps to clear it;
    cut short there, every round missed the margin and the command stayed at the previous one, the pinch 96 mm
    open, frame after frame."""
    hand = HandKinematics(load_hand_config(write_folder(propose(SHADOW), tmp_path / "shadow")))
    frame = json.loads(
        (Path(__file__).parent / "data" / "collisions" / "shadow_little_pinch_frame466.json").read_text()
    )
    q, k, lo, hi, prev = (np.array(frame[n]) for n in ("q", "k", "lo", "hi", "prev"))
    step = CollisionStep(hand, MARGIN)
    out = step(q, k, lo, hi, prev, frame["trust"])
    assert step.last_rounds > 0
    assert checked_distances(step, out, k).min() >= MARGIN - 1e-6
    little, thumb = hand.fingers.index("little"), hand.fingers.index("thumb")

    def gap(x: np.ndarray) -> float:
        tips = hand.tip_positions(x)
        return float(np.linalg.norm(tips[little] - tips[thumb]))

    assert gap(out) < gap(prev) - 0.01  # the pinch closes towards the IK's command (14 mm of its 17 this frame)


def test_a_persons_little_pinch_on_the_shadow_hand_closes_as_far_as_without_the_step(tmp_path: Path) -> None:
    """The person's keypoints (tests/data/human, 30 Hz) fitted and mapped frame by frame with their stamps, as the
    services do: the Shadow thumb–little gap of the commands closes with the step to within 1 mm of the gap
    without it (1.01 against 1.04 mm). Each of the two rules it rests on matters: with the palm–lfknuckle pair
    kept (a wall at half of LFJ5) the pinch stays 9 mm open; with the joint-mapped ring's correction held to the
    IK's trust region (pushed aside by the little finger, it lags and stays in the thumb's way), 4 mm."""
    from shared.algorithms.fitting.fit import KeypointFitter
    from shared.algorithms.mapping import MappingSession
    from shared.models.human.keypoint_files import load_keypoints

    ph = load_hand("paradigmatic")
    th = HandKinematics(load_hand_config(write_folder(propose(SHADOW), tmp_path / "shadow")))
    recording = load_keypoints(Path(__file__).parent / "data" / "human" / "keypoints_mediapipe.npz")
    fitter = KeypointFitter(ph)
    frames = [(fitter.fit(p, float(t)).q, round(float(t) * 1e9)) for p, t in zip(recording.points, recording.times)]
    assert len(frames) == 621  # every frame of the clip has a hand, and none is rejected
    little, thumb = th.fingers.index("little"), th.fingers.index("thumb")

    def closest(on: bool) -> float:
        """[m] the smallest thumb–little tip gap over the session's commands"""
        session = MappingSession(Mapper(ph, th, resolve_parameters(th.config.mapping, {"collision_avoidance": on})))
        tips = (th.tip_positions(session.step(q, stamp).q) for q, stamp in frames)
        return min(float(np.linalg.norm(t[little] - t[thumb])) for t in tips)

    without = closest(False)
    assert without < 0.002  # the person's pinch reaches the Shadow hand's thumb without the step
    assert closest(True) < without + 0.001


def test_a_pinch_pair_is_cleared_as_its_gain_fades_not_left_to_the_frame_it_reaches_zero() -> None:
    """ubhand4's thumb–index pinch held: the distal links overlap where the tips meet, which is allowed at k = 1;
    at a k that has all but faded (1e-4 here; the random motion's k rose to ~1e-7 and fell back while the joint
    map's thumb went 13 mm into the index) the pair is a constraint again, cleared to the margin less its k's small
    allowance."""
    ph, th = load_hand("paradigmatic"), load_hand("ubhand4")
    mapper = Mapper(ph, th, resolve_parameters(th.config.mapping, {"mode": "workspace", "collision_avoidance": False}))
    pose = np.array(contact_pose("paradigmatic", "index"))
    q = mapper.solve(pose).q
    for _ in range(40):  # the IK's trust region: a few dozen frames to the tips' contact
        q = mapper.solve(pose, q).q
    step = CollisionStep(th, MARGIN)
    pinch = step.model.arrays.pair_pinch == th.fingers.index("index")
    assert _all_distances(step, q)[pinch].min() < 0.0, "the held pinch's distal links do not overlap"
    k = np.zeros(len(th.fingers))
    k[[th.fingers.index("thumb"), th.fingers.index("index")]] = 1.0
    assert checked_distances(step, q, k).min() >= MARGIN  # nothing else in contact
    assert step(q, k, th.lower, th.upper) is q
    k[k > 0] = 1e-4
    cleared = step(q, k, th.lower, th.upper)
    allowed = collision_kernel.PINCH_OVERLAP * 1e-4 / collision_kernel.RELEASE_K
    assert step.last_rounds > 0
    assert _all_distances(step, cleared)[pinch].min() >= MARGIN - allowed - 1e-6


def _all_distances(step: CollisionStep, q: np.ndarray) -> np.ndarray:
    """(P,) [m] the signed distance of every pair of the model at q, a pinch's included."""
    joints, arrays = step.tree.joints, step.model.arrays
    o_rot, o_pos = np.empty((len(joints.parent), 3, 3)), np.empty((len(joints.parent), 3))
    forward(*joints, np.ascontiguousarray(q, dtype=float), o_rot, o_pos)
    d = np.empty(len(arrays.pairs))
    ck.pair_distances(*arrays[:6], arrays.pairs, o_rot, o_pos, d)
    return d
