import sys

import services.source
from shared.runtime.service import service_main

sys.exit(service_main(services.source))
