"""A stand-in for a ROS 2 node on rmw_zenoh, for `handmap bench ros2 --rmw-zenoh`: `python -m
shared.apps.bench.rmw_zenoh_listener CONNECT DOMAIN_ID TOPIC CAPACITY`.

No rmw_zenoh exists on this machine, so this plain Zenoh process does what such a node does with a
`sensor_msgs/JointState` subscription: it waits until the publisher's liveliness token (`MP`, the topic, the type)
is in the graph, subscribes to the topic's key expression into a queue of DEPTH messages (the oldest dropped when
full, as rmw_zenoh's keep-last subscription queue does), and a thread of its own (the executor's take) reads each
message's attachment and decodes its CDR payload into a JointState with rclpy's deserializer (the type support an
rmw's take uses). Right after the decode it notes (sequence number, source timestamp, time.time_ns()) into arrays
made for CAPACITY messages.

Prints {"matched": TOKEN} once the publisher is seen, {"count"} progress at most every PROGRESS_S, and at SIGTERM
or SIGINT one line {"seq": [...], "stamps_ns": [...], "received_ns": [...]}, then exits 0.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time

import numpy as np
import zenoh
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from shared.wire.transport.config import settings_for
from shared.wire.transport.rmw_zenoh import (
    ADMIN_SPACE,
    JOINT_STATE_HASH,
    JOINT_STATE_TYPE,
    PUBLISHER,
    mangle,
    parse_attachment,
    topic_key,
)

PROGRESS_S = 0.05  # [s] the least time between two progress lines
DEPTH = 1000  # [messages] the subscription's queue: keep last 1000, as the publisher declares


def main(argv: list[str]) -> int:
    connect, domain, topic, capacity = argv[0], int(argv[1]), argv[2], int(argv[3])
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    seqs = np.zeros(capacity, dtype=np.int64)
    stamps = np.zeros(capacity, dtype=np.int64)
    received = np.zeros(capacity, dtype=np.int64)
    count = [0]

    def take(subscriber) -> None:
        while True:
            try:
                sample = subscriber.recv()
            except zenoh.ZError:  # the session closed
                return
            attachment = parse_attachment(sample.attachment.to_bytes())
            deserialize_message(sample.payload.to_bytes(), JointState)  # what the node's callback would be given
            now = time.time_ns()
            i = count[0]
            if i < capacity:
                seqs[i], stamps[i], received[i] = attachment.sequence_number, attachment.source_timestamp_ns, now
            count[0] = i + 1

    matched = threading.Event()
    topic_chunks = f"{mangle(topic)}/{JOINT_STATE_TYPE}/{JOINT_STATE_HASH}"
    token_pattern = f"{ADMIN_SPACE}/{domain}/*/*/*/{PUBLISHER}/**/{topic_chunks}/*"

    def on_token(sample) -> None:
        if sample.kind == zenoh.SampleKind.PUT and not matched.is_set():
            print(json.dumps({"matched": str(sample.key_expr)}), flush=True)
            matched.set()

    config = settings_for("observer", environ={"HANDMAP_CONNECT": connect}).build()
    with zenoh.open(config) as session:
        key = topic_key(domain, topic, JOINT_STATE_TYPE, JOINT_STATE_HASH)
        subscriber = session.declare_subscriber(key, zenoh.handlers.RingChannel(DEPTH))
        threading.Thread(target=take, args=(subscriber,), daemon=True).start()
        session.liveliness().declare_subscriber(token_pattern, on_token, history=True)
        while not stop.wait(PROGRESS_S):
            print(json.dumps({"count": count[0]}), flush=True)
        kept = min(count[0], capacity)
        dump = {"seq": seqs, "stamps_ns": stamps, "received_ns": received}
        print(json.dumps({k: v[:kept].tolist() for k, v in dump.items()}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
