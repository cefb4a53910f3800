"""The processes of the service graph. Each is thin: options, then a node of `shared/nodes` adapted to Zenoh.

`shared.runtime.entry` comes first in every service process: it sets up single-threaded BLAS before numpy loads.
"""

import shared.runtime.entry  # noqa: F401
