import sys

import services.metrics
from shared.service import service_main

sys.exit(service_main(services.metrics))
