import sys

import services.sim
from shared.runtime.service import service_main

sys.exit(service_main(services.sim))
