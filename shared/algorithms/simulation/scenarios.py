"""Where the grasp scenarios put their object for a target hand, so the service simulator and the evaluation
place the same object at the same spot.

- sphere: the sphere the joint-mapped hand closes on (`sphere_for`). The PH closing motion (`motions.closing`)
  is mapped through the joint map; the TH's open and closed poses give, for a candidate centre c, each finger's
  distance from c to its nearest link surface (PyBullet's collision shapes, no dynamics): d_f,open and d_f,closed.
  The radius is halfway between the farthest closed finger and the nearest open one, so every finger (the thumb
  included) starts clear of the sphere and ends pressing into it; the centre maximizes that margin (Nelder–Mead
  from the closed fingertips' centroid); the radius is capped at `SPHERE_MAX_RADIUS_FRACTION` of the TH's open
  thumb–index tip distance, a hand-sized object (without the cap the margin grows with ever larger spheres
  resting on the fingertips).
- cylinder: a thin rod (axis along the hand frame's x) centred where the target's thumb and index tips are when
  the PH's rod pinch (`motions.rod_pinch`, the cylinder scenario's motion) reaches its contact, mapped by the
  mapping that drives the hand (`rod_for`): the hybrids' tips meet where their IK, pulled towards the joint map,
  brings them, not where a Cartesian solve from the joint map would, so each mapping has its own place. Found
  by mapping the pinch up to the PH contact, without a simulator: up to the first touch a run with the rod
  follows the same path. The service simulator and the evaluation place it the same way.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from shared.algorithms.mapping import Mapper, MappingSession, build_mapper
from shared.algorithms.mapping.joint_map import JointMap
from shared.models.hands import HandKinematics, load_hand
from shared.models.human.motions import APPROACH, closing, rod_pinch

SHAPES = ("sphere", "cylinder")
CYLINDER_RADIUS = 0.004  # [m]
CYLINDER_LENGTH = 0.08  # [m]
SPHERE_MAX_RADIUS_FRACTION = 0.3  # [-] of the TH's open thumb–index tip distance
PROBE_REACH = 1.0  # [m] distances beyond this are not looked for


@dataclass(frozen=True)
class GraspObject:
    name: str
    shape: str  # "sphere" | "cylinder"
    position: tuple[float, float, float]  # centre in the target hand frame [m]
    radius: float  # [m]
    length: float = 0.0  # cylinders [m]


@dataclass(frozen=True)
class SpherePlacement:
    """How `sphere_for` chose the sphere: the margin [m] (every finger's links at least this far outside it in the
    open hand and inside it in the closed one), the radius cap [m], and each finger's distances [m]."""

    sphere: GraspObject
    margin: float
    radius_cap: float
    open_distance: dict[str, float]
    closed_distance: dict[str, float]


class _Probe:
    """Distances from a point to each finger's links (collision shapes) of the TH at a pose."""

    def __init__(self, hand: HandKinematics):
        import pybullet

        from shared.algorithms.simulation.hand import SimulatedHand

        self._pb = pybullet
        self.sim = SimulatedHand(hand)
        c = self.sim.client
        shape = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=1e-6, physicsClientId=c)
        self.body = pybullet.createMultiBody(0.0, shape, basePosition=[0.0, 0.0, 10.0], physicsClientId=c)

    def distances(self, q: np.ndarray, centre: np.ndarray) -> dict[str, float]:
        pb, sim = self._pb, self.sim
        sim.reset(q)
        pb.resetBasePositionAndOrientation(
            self.body, [float(v) for v in centre], [0, 0, 0, 1], physicsClientId=sim.client
        )
        out = {}
        for finger, links in sim.finger_links.items():
            points = [
                p[8]
                for link in links
                for p in pb.getClosestPoints(
                    sim.body, self.body, PROBE_REACH, linkIndexA=link, physicsClientId=sim.client
                )
            ]
            out[finger] = min(points, default=PROBE_REACH)
        return out

    def close(self) -> None:
        self.sim.close()


@cache
def sphere_for(target: str, primary: str = "paradigmatic") -> SpherePlacement:
    """The sphere of the sphere grasp for `target` (module docstring), with how it was chosen."""
    from scipy.optimize import minimize

    ph, th = load_hand(primary), load_hand(target)
    joint_map = JointMap(ph, th)
    motion = closing(ph)
    q_open, q_closed = joint_map(motion.at(0.0)), joint_map(motion.at(motion.duration))
    tips_open = th.tip_positions(q_open)
    d_open = float(np.linalg.norm(tips_open[th.fingers.index("index")] - tips_open[th.fingers.index("thumb")]))
    cap = SPHERE_MAX_RADIUS_FRACTION * d_open
    probe = _Probe(th)
    try:

        def fit(centre: np.ndarray) -> tuple[float, float, dict[str, float], dict[str, float]]:
            far, near = probe.distances(q_open, centre), probe.distances(q_closed, centre)
            lo, hi = max(near.values()), min(far.values())
            radius = min(0.5 * (lo + hi), cap)
            return min(hi - radius, radius - lo), radius, far, near

        start = th.tip_positions(q_closed).mean(axis=0)
        simplex = start + np.vstack([np.zeros(3), 0.02 * np.eye(3)])
        best = minimize(
            lambda c: -fit(c)[0],
            start,
            method="Nelder-Mead",
            options={"xatol": 1e-4, "fatol": 1e-5, "initial_simplex": simplex},
        )
        margin, radius, far, near = fit(best.x)
    finally:
        probe.close()
    x, y, z = best.x
    sphere = GraspObject("sphere", "sphere", (float(x), float(y), float(z)), float(radius))
    return SpherePlacement(sphere, float(margin), float(cap), far, near)


# [Hz] the pinch's frames when placing the rod: the evaluation's frame rate. A graph maps at its source's rate;
# the place differs only where the velocity limit binds (allegro and ubhand4, workspace: 0.02 and 0.4 mm at 500 Hz).
PLACEMENT_RATE_HZ = 200.0


def rod_for(mapper: Mapper, frame_rate: float = PLACEMENT_RATE_HZ) -> GraspObject:
    """The thin rod where `mapper`'s TH thumb and index tips are when the PH's rod pinch, mapped at `frame_rate`
    [Hz] frames of motion time (as the velocity limit sees them), reaches its contact."""
    target = mapper.target
    pinch = rod_pinch(mapper.primary)
    session = MappingSession(mapper)
    frames = round(APPROACH * frame_rate)
    for i in range(frames + 1):
        t = i / frame_rate
        result = session.step(pinch(t), round(t * 1e9))
    tips = target.tip_positions(result.q)
    centre = 0.5 * (tips[target.fingers.index("thumb")] + tips[target.fingers.index("index")])
    x, y, z = centre
    return GraspObject("cylinder", "cylinder", (float(x), float(y), float(z)), CYLINDER_RADIUS, CYLINDER_LENGTH)


@cache
def grasp_object(
    scenario: str, target: str, primary: str = "paradigmatic", mode: str | None = None
) -> GraspObject | None:
    """The object of `scenario` for the target hand driven by the mapping `mode` (None: the hand's own, its
    hand.toml `[mapping]`), or None for scenarios without one (the sphere's place does not depend on the mapping:
    it is grasped on the joint map)."""
    if scenario not in SHAPES:
        return None
    if scenario == "sphere":
        return sphere_for(target, primary).sphere
    return rod_for(build_mapper(primary, target, {"mode": mode} if mode else {}))
