import sys

import services.mapper
from shared.runtime.service import service_main

sys.exit(service_main(services.mapper))
