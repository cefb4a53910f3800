"""The tests' ROS 2 subscriber process: `python tests/ros2_listener.py TYPE:TOPIC ...`, the benchmark's own
(shared/apps/bench/ros2_listener.py: what it prints is described there)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from shared.apps.bench.ros2_listener import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
