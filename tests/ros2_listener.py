"""The tests' ROS 2 subscriber process: `python tests/ros2_listener.py TYPE:TOPIC ...`, the benchmark's own
(shared/apps/bench/ros2_listener.py: what it prints is described there)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.apps.bench.ros2_listener import TYPES, main

if __name__ == "__main__":
    if any(spec.startswith("tf:") for spec in sys.argv[1:]):
        from services.ros2.tf2_type import tf_message_class

        TYPES["tf"] = tf_message_class()  # decoded by rclpy's own deserializer, as any ROS node's
    sys.exit(main(sys.argv[1:]))
