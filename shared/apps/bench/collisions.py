"""`handmap bench collisions`: how often the mapper's commands put a robot finger through another or the palm,
measured on the URDF's exact geometry (PyBullet's `getClosestPoints`), with the collision step and without it.

Per hand and input (the tip-to-tip motion, the smooth random motion, a person's keypoints fitted to the PH), the
commands of a mapping session (frames stamped at `rate`, so the velocity limit applies as in the service) are set
on the hand's URDF in PyBullet, and every pair the hand's collision model names (links of different fingers, a
finger against the palm, neighbours in the tree left out) is measured: what the hand's geometry does, not what the
model's capsules do. The pairs the model leaves out because they touch at the zero pose (allegro's thumb base in
its palm box) are left out here too: they overlap in every pose near it, step or no step. A pinch's pair (the
thumb's and a finger's distal links) is not counted while that finger's gain k > 0: they are meant to touch.
Reported: the share of commands with a pair deeper than `DEPTH` and the deepest, per group of pairs.
"""

from __future__ import annotations

import numpy as np

from shared.algorithms.mapping import Mapper, MappingSession, resolve_parameters
from shared.core.c_output import silenced
from shared.models.hands import HandKinematics, load_hand
from shared.models.human.motions import make_motion, tip_to_tip

DEPTH = 0.001  # [m] a pair overlapping deeper than this counts
INPUTS = ("tip_to_tip", "random")


def _ph_frames(ph: HandKinematics, th: HandKinematics, name: str, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """(times (T,) [s], PH joint vectors (T, 20) [rad]) of an input: a motion's name, or a keypoint file."""
    if name == "tip_to_tip":
        opposing = tuple(th.config.finger(f).source for f in th.fingers if f != "thumb")
        motion = tip_to_tip(ph, tuple(f for f in ("index", "middle", "ring", "little") if f in opposing))
    elif name in INPUTS:
        motion = make_motion(name, ph)
    else:
        return _keypoint_frames(ph, name)
    times = np.arange(0.0, motion.duration, 1.0 / rate)
    return times, np.array([motion(float(t)) for t in times])


def _keypoint_frames(ph: HandKinematics, path: str) -> tuple[np.ndarray, np.ndarray]:
    from shared.algorithms.fitting.fit import KeypointFitter
    from shared.core.errors import MessageError
    from shared.models.human.keypoint_files import load_keypoints

    rec = load_keypoints(path)
    fitter = KeypointFitter(ph)
    times, qs = [], []
    for points, t, detected in zip(rec.points, rec.times, rec.detected):
        if not detected or not np.isfinite(points).all():
            continue
        try:
            qs.append(fitter.fit(points, float(t)).q)
        except MessageError:
            continue
        times.append(float(t))
    return np.array(times), np.array(qs)


class ExactPairs:
    """The hand's URDF in a PyBullet client of its own, self-collision off (only measured, never simulated)."""

    def __init__(self, hand: HandKinematics, pairs: list[tuple[str, str, int]]):
        import pybullet

        self.pb, self.hand = pybullet, hand
        self.client = pybullet.connect(pybullet.DIRECT)
        with silenced(1, 2):
            self.body = pybullet.loadURDF(
                str(hand.config.urdf),
                useFixedBase=True,
                flags=pybullet.URDF_USE_IMPLICIT_CYLINDER,
                physicsClientId=self.client,
            )
        link_of, joint_of = {hand.urdf.root_link: -1}, {}
        for i in range(pybullet.getNumJoints(self.body, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.body, i, physicsClientId=self.client)
            link_of[info[12].decode()] = i
            joint_of[info[1].decode()] = i
        # Bullet's convex shapes (cylinders, boxes, meshes) carry a collision margin that reads them ~1 mm larger
        # each than the URDF says: set to 0, the distances are the URDF's geometry's.
        for link in [-1, *range(pybullet.getNumJoints(self.body, physicsClientId=self.client))]:
            pybullet.changeDynamics(self.body, link, collisionMargin=0.0, physicsClientId=self.client)
        self.joints = [joint_of[n] for n in hand.full_joint_names]
        self.pairs = [(link_of[a], link_of[b], pinch) for a, b, pinch in pairs]

    def distances(self, q: np.ndarray, k: np.ndarray) -> np.ndarray:
        """(P,) [m] the signed distance of each pair at q (+inf: farther than 1 cm, or a pinch's pair at k > 0)."""
        pb, c = self.pb, self.client
        for j, value in zip(self.joints, self.hand.full_positions(q)):
            pb.resetJointState(self.body, j, float(value), physicsClientId=c)
        out = np.full(len(self.pairs), np.inf)
        for i, (a, b, pinch) in enumerate(self.pairs):
            if pinch >= 0 and k[pinch] > 0:
                continue
            close = pb.getClosestPoints(self.body, self.body, 0.01, linkIndexA=a, linkIndexB=b, physicsClientId=c)
            if close:
                out[i] = min(p[8] for p in close)
        return out

    def close(self) -> None:
        self.pb.disconnect(physicsClientId=self.client)


def run(hands: list[str], inputs: list[str], rate: float = 200.0, mode: str = "workspace") -> dict:
    """The figures of the module docstring, per hand, input and `step` on/off."""
    ph = load_hand("paradigmatic")
    out: dict = {"depth_mm": DEPTH * 1e3, "rate_hz": rate, "mode": mode, "hands": {}}
    for hand in hands:
        th = load_hand(hand)
        per_hand: dict = {}
        mappers = {
            on: Mapper(ph, th, resolve_parameters(th.config.mapping, {"mode": mode, "collision_avoidance": on}))
            for on in (False, True)
        }
        step = mappers[True].collisions
        assert step is not None
        model = step.model
        pairs = list(model.link_pairs)
        finger_of = {s.link: s.finger for s in model.shapes}
        palm = [finger_of[a] is None or finger_of[b] is None for a, b, _ in pairs]
        exact = ExactPairs(th, pairs)
        try:
            for name in inputs:
                times, qs = _ph_frames(ph, th, name, rate)
                row: dict = {"frames": len(times)}
                for on, mapper in mappers.items():
                    session = MappingSession(mapper)
                    deep = {"finger_finger": 0, "finger_palm": 0, "any": 0}
                    deepest = {"finger_finger": 0.0, "finger_palm": 0.0}
                    changed, largest = 0, 0.0
                    for t, q_ph in zip(times, qs):
                        result = session.step(q_ph, round(t * 1e9))
                        if on and mapper.collisions is not None and mapper.collisions.last_rounds != 0:
                            changed += 1
                            largest = max(largest, mapper.collisions.last_change)
                        d = exact.distances(result.q, result.k)
                        any_deep = False
                        for group, mask in (("finger_palm", np.array(palm)), ("finger_finger", ~np.array(palm))):
                            worst = float(d[mask].min()) if mask.any() else np.inf
                            if worst < -DEPTH:
                                deep[group] += 1
                                any_deep = True
                            deepest[group] = max(deepest[group], -worst if np.isfinite(worst) else 0.0)
                        deep["any"] += any_deep
                    n = max(len(times), 1)
                    row["step" if on else "without"] = {
                        "deeper_percent": {g: 100.0 * v / n for g, v in deep.items()},
                        "deepest_mm": {g: v * 1e3 for g, v in deepest.items()},
                        **({"changed_percent": 100.0 * changed / n, "largest_change_rad": largest} if on else {}),
                    }
                per_hand[name] = row
        finally:
            exact.close()
        per_hand["model"] = model.describe()
        out["hands"][hand] = per_hand
    return out
