"""Any set of the graph's nodes in lock-step on a simulated clock, wired by their streams: each round every node
takes what was published to its streams and publishes what it returns — deterministic, as fast as the CPU allows.

The messages pass between the nodes as they would over the transport (stamped with sequence numbers and the
simulated time by the publishing node's name), so a lock-step run exercises the code the services run: the
evaluation (source → mapper → simulator → source) and the offline replays of a recording use it.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping
from typing import Any

from google.protobuf.message import Message

from shared.nodes.base import Envelope, Node
from shared.wire.messages import Stamper, has_header
from shared.wire.transport.keys import stream_matches


class LockStep:
    """`step()` runs one round at the simulated time `rounds / rate_hz` and returns its outputs by stream.

    In a round the nodes step in the order given; a node takes this round's outputs of the nodes before it and the
    last round's of those after it (feedback, such as the simulator's state to the source: one frame later, as on
    the transport), in publication order. A node never takes its own outputs."""

    def __init__(self, nodes: Mapping[str, Node], rate_hz: float):
        """`nodes`: name (its messages' publisher) -> node, in stepping order; `rate_hz` [Hz]: rounds a second."""
        if not rate_hz > 0:
            raise ValueError(f"rate_hz {rate_hz}: expected > 0")
        self.nodes = dict(nodes)
        self.rate_hz = rate_hz
        self.rounds = 0
        self._inbox: dict[str, list[Envelope]] = {name: [] for name in self.nodes}
        self._stampers: dict[tuple[str, str], Stamper] = {}

    @property
    def now_ns(self) -> int:
        """The simulated time of the next round [ns]."""
        return round(self.rounds / self.rate_hz * 1e9)

    def step(self) -> dict[str, list[Any]]:
        now_ns = self.now_ns
        self.rounds += 1
        published: dict[str, list[Any]] = defaultdict(list)
        for name, node in self.nodes.items():
            inputs, self._inbox[name] = self._inbox[name], []
            for envelope in node.step(inputs, now_ns):
                message = envelope.message
                # (a node may pass bytes, or records of its own such as the ros2 node's ROS side: not stamped)
                if isinstance(message, Message) and has_header(type(message)):  # type: ignore[arg-type]  # (hashable)
                    stamper = self._stampers.get((name, envelope.stream))
                    if stamper is None:
                        stamper = self._stampers[(name, envelope.stream)] = Stamper(name)
                    stamper.stamp(message, now_ns)
                published[envelope.stream].append(message)
                for other, receiver in self.nodes.items():
                    if other != name and any(stream_matches(p, envelope.stream) for p in receiver.subscribes):
                        self._inbox[other].append(envelope)
        return published
