import sys

import services.ros2
from shared.runtime.entry import service_main

sys.exit(service_main(services.ros2))
