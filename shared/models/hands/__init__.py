"""Hand models: `hands/<name>/` folders (URDF + hand.toml) found by name or path, loaded into kinematics."""

from shared.models.hands.config import Finger, HandConfig, HandFrame, JointMapEntry, load_hand_config
from shared.models.hands.kinematics import FingerPoses, HandKinematics
from shared.models.hands.registry import builtin_hands_dir, find_hand, hand_names, load_hand

__all__ = [
    "Finger",
    "FingerPoses",
    "HandConfig",
    "HandFrame",
    "HandKinematics",
    "JointMapEntry",
    "builtin_hands_dir",
    "find_hand",
    "hand_names",
    "load_hand",
    "load_hand_config",
]
