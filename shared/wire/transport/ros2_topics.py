"""ROS 2 topic names of handmap's streams, shared by the live bridge (shared/nodes/ros2_bridge.py) and the bag
export (shared/wire/recording/ros2_bag.py), so that `ros2 bag play` of a session and a live session publish on the
same topics.

Each side's PH joints have their own topic, named with the side as the PH's own name and TF prefix are: the right
PH keeps the topic it had before there were two sides (`/handmap/ph/joint_states`), the left's is
`/handmap/ph_left/joint_states`. A target hand's topics carry its name, and so its side (`shadow_left`).
"""

from __future__ import annotations

import re

PH_JOINT_STATES_TOPIC = "/handmap/ph/joint_states"


def side_topic(topic: str, side: str) -> str:
    """The PH joint-state topic of `side` given the right PH's `topic`: `topic` itself for the right; for the left,
    its `ph` token as `ph_left`, else its last token with `_left` appended (a user's `/glove/joints` →
    `/glove/joints_left`)."""
    if side == "right":
        return topic
    tokens = topic.split("/")
    if "ph" in tokens:
        tokens[tokens.index("ph")] = f"ph_{side}"
    else:
        tokens[-1] += f"_{side}"
    return "/".join(tokens)


def ros_name_token(name: str) -> str:
    """A hand name as one ROS 2 topic-name token: handmap allows '-' and '.', ROS only letters, digits and single
    underscores, and no leading digit."""
    token = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", name)).strip("_") or "hand"
    return f"hand_{token}" if token[0].isdigit() else token
