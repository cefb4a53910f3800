import sys

import services.router
from shared.runtime.service import service_main

sys.exit(service_main(services.router))
