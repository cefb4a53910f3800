import sys

import services.recorder
from shared.runtime.entry import service_main

sys.exit(service_main(services.recorder))
