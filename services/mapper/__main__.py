import sys

import services.mapper
from shared.runtime.entry import service_main

sys.exit(service_main(services.mapper))
