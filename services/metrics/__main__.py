import sys

import services.metrics
from shared.runtime.entry import service_main

sys.exit(service_main(services.metrics))
