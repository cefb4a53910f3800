"""The command path's CPU wakeup-latency request (Linux PM QoS)."""

from __future__ import annotations

import os
import struct

import pytest

from shared.runtime.cpu_latency import DEVICE, cpu_latency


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
