"""The command path's CPU wakeup-latency request (Linux PM QoS) and the mapper's polling receive."""

from __future__ import annotations

import os
import struct
import threading

import pytest
import zenoh

from shared.cpu_latency import DEVICE, cpu_latency
from shared.transport.channels import Newest


def current_bound_us() -> int:
    with open(DEVICE, "rb") as f:  # reading the device gives the bound in force, over every request
        return struct.unpack("i", f.read(4))[0]


def test_a_negative_bound_requests_nothing() -> None:
    with cpu_latency(-1) as held:
        assert held == "not requested"


@pytest.mark.skipif(not os.access(DEVICE, os.W_OK), reason=f"{DEVICE} not writable here")
def test_the_bound_holds_while_requested_and_ends_with_the_request() -> None:
    before = current_bound_us()
    with cpu_latency(0) as held:
        assert held == "held at 0 us"
        assert current_bound_us() == 0
    if before != 0:  # (another process of this machine may hold 0 too)
        assert current_bound_us() == before


def test_a_polling_receiver_gets_every_newest_sample() -> None:
    config = zenoh.Config()
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    with zenoh.open(config) as session:
        newest = Newest(session, "test/spin", spin_s=0.002)
        got: list[bytes] = []
        done = threading.Event()

        def consume() -> None:
            for item in newest:
                got.append(item.payload)
                if item.payload == b"9":
                    done.set()
                    return

        worker = threading.Thread(target=consume, daemon=True)
        worker.start()
        for i in range(10):
            session.put("test/spin", str(i).encode())
            threading.Event().wait(0.005)  # slower than the poll: each sample is taken as it comes
        assert done.wait(5)
        assert got[-1] == b"9" and len(got) >= 5
