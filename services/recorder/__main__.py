import sys

import services.recorder
from shared.runtime.service import service_main

sys.exit(service_main(services.recorder))
