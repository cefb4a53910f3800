"""Where the grasp scenarios put their object for a target hand, so the service simulator and the evaluation
place the same object at the same spot.

- sphere: centred on the target fingertips' centroid when the joint-mapped PH hand is closed, with half the mean
  distance of the open-hand tips from that centre as radius (kept clear of the palm), so every finger meets it
  on its way in;
- cylinder: a thin rod (axis along the hand frame's x) centred where the target's thumb and index tips meet when
  the PH pinch is mapped Cartesian, so the pinch closes on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from shared.hands import load_hand
from shared.human.motions import closing, contact_pose, open_pose
from shared.mapping import build_mapper
from shared.mapping.joint_map import JointMap

SHAPES = ("sphere", "cylinder")
CYLINDER_RADIUS = 0.004  # [m]
CYLINDER_LENGTH = 0.08  # [m]


@dataclass(frozen=True)
class GraspObject:
    name: str
    shape: str  # "sphere" | "cylinder"
    position: tuple[float, float, float]  # centre in the target hand frame [m]
    radius: float  # [m]
    length: float = 0.0  # cylinders [m]


@cache
def grasp_object(scenario: str, target: str, primary: str = "paradigmatic") -> GraspObject | None:
    """The object of `scenario` for the target hand, or None for scenarios without one."""
    if scenario not in SHAPES:
        return None
    ph, th = load_hand(primary), load_hand(target)
    if scenario == "sphere":
        joint_map = JointMap(ph, th)
        q_closed = closing(ph).at(1e9)
        tips_closed = th.tip_positions(joint_map(q_closed))
        centre = tips_closed.mean(axis=0)
        tips_open = th.tip_positions(joint_map(open_pose(ph)))
        # Half the tips' travel, and clear of the palm (the hand frame's z is the palm normal).
        reach = 0.5 * np.linalg.norm(tips_open - centre, axis=1).mean()
        radius = float(np.clip(min(reach, 0.8 * centre[2]), 0.01, 0.05))
        return GraspObject("sphere", "sphere", tuple(float(v) for v in centre), radius)
    mapper = build_mapper(primary, target, {"mode": "cartesian"})
    q = np.array(contact_pose(ph.name, "index"))
    result = None
    for _ in range(20):  # warm-started solves converge onto the pinch
        result = mapper.solve(q, None if result is None else result.q)
    tips = th.tip_positions(result.q)
    fingers = th.fingers
    centre = 0.5 * (tips[fingers.index("thumb")] + tips[fingers.index("index")])
    return GraspObject("cylinder", "cylinder", tuple(float(v) for v in centre), CYLINDER_RADIUS, CYLINDER_LENGTH)
