"""The floor of the pipeline benchmark: a process that republishes every sample it receives, nothing else.

`python -m shared.apps.bench.relay --connect ENDPOINT --prefix KEY --size N` subscribes to <prefix>/in and publishes
a payload of N bytes on <prefix>/out for each sample, with the QoS of the command stream, carrying the
incoming payload's first 8 bytes (the origin's timestamp) so the origin can time the round.
"""

from __future__ import annotations

import argparse
import contextlib
import threading

import zenoh

from shared.runtime.signals import stop_on_signals
from shared.wire.transport import config as zconfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--prefix", required=True)
    parser.add_argument("--size", type=int, default=200)
    zconfig.add_arguments(parser)
    args = parser.parse_args()
    stop = threading.Event()
    stop_on_signals(stop)
    pad = bytes(max(0, args.size - 8))
    with zenoh.open(zconfig.settings_for("relay", args).build()) as session:
        pub = session.declare_publisher(
            f"{args.prefix}/out",
            congestion_control=zenoh.CongestionControl.DROP,
            priority=zenoh.Priority.REAL_TIME,
            express=True,
        )

        def relay(sample: zenoh.Sample) -> None:
            with contextlib.suppress(zenoh.ZError):  # a sample still arriving while the session closes
                pub.put(sample.payload.to_bytes()[:8] + pad)

        session.declare_subscriber(f"{args.prefix}/in", relay)
        stop.wait()


if __name__ == "__main__":
    main()
