import sys

import services.sim
from shared.runtime.entry import service_main

sys.exit(service_main(services.sim))
