import sys

import services.router
from shared.runtime.entry import service_main

sys.exit(service_main(services.router))
