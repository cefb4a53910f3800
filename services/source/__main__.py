import sys

import services.source
from shared.runtime.entry import service_main

sys.exit(service_main(services.source))
