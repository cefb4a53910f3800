"""Joint mapping (eqs. 9-10): each target joint takes one primary joint's angle, scaled and offset, clamped."""

from __future__ import annotations

import numpy as np

from shared.core.errors import HandConfigError
from shared.models.hands import HandKinematics


class JointMap:
    """q_TH = clamp(scale * q_PH[source] + offset) for every actuated target joint, in one vectorized step."""

    def __init__(self, primary: HandKinematics, target: HandKinematics):
        cfg = target.config
        index = {name: i for i, name in enumerate(primary.joint_names)}
        src, scale, offset = [], [], []
        for joint in target.joint_names:
            entry = cfg.joint_map[joint]
            if entry.source not in index:
                raise HandConfigError(
                    f"{cfg.folder / 'hand.toml'}: [joint_map] {joint} maps from {entry.source!r}, "
                    f"which is not a joint of the primary hand {primary.name!r}"
                )
            src.append(index[entry.source])
            scale.append(entry.scale)
            offset.append(entry.offset)
        self.source = np.array(src, dtype=np.intp)
        self.scale = np.array(scale)
        self.offset = np.array(offset)
        self.lower, self.upper = target.lower, target.upper

    def __call__(self, q_primary: np.ndarray) -> np.ndarray:
        q = self.scale * q_primary[self.source] + self.offset
        return np.minimum(np.maximum(q, self.lower), self.upper)
