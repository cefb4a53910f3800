"""The metrics logger's live stream rates, in process on a fake clock: on the messages' own stamps, so a logger
seconds behind the session (a backlog after the machine paused) still shows the streams' rates, and a failed try
(no stream with two samples yet) is not repeated at every message — it was, with the window on the receive clock:
once behind by more than the window, every message re-ran it, and the logger never caught up (seen at 1 kHz:
metrics 44 % of a core, thousands of messages unhandled at the stop, no latency figures)."""

from __future__ import annotations

from shared.nodes import metrics as metrics_node
from shared.nodes.metrics import MetricsNode
from shared.wire.messages import HandJoints, Stamper
from shared.wire.transport.keys import Keys

MS = 1_000_000  # [ns]
T0 = 1_800_000_000_000_000_000  # [ns]


class RateSink:
    """The viewer's side the rates need: what was logged, when."""

    primary = "paradigmatic"
    hand_names = ()  # no hand drawn

    def __init__(self) -> None:
        self.rates: list[tuple[str, int, float]] = []

    def log_rate(self, stream: str, t_ns: int, hz: float) -> None:
        self.rates.append((stream, t_ns, hz))

    def log_object(self, *args) -> None:
        pass


def _feed(node: MetricsNode, frames: int, behind_ns: int) -> None:
    keys, stamper = node.keys, Stamper("source")
    for i in range(frames):
        frame = HandJoints(hand="paradigmatic", positions=[0.0] * 20, scenario="tip_to_tip")
        stamper.stamp(frame, T0 + i * MS)  # 1 kHz
        node.on_message(keys.ph_joints, frame.SerializeToString(), T0 + i * MS + behind_ns)


def test_a_logger_seconds_behind_still_logs_the_rate_once_a_second() -> None:
    node = MetricsNode(Keys("rates"), {}, "paradigmatic")
    sink = RateSink()
    node.attach_viewer(sink)
    _feed(node, 5000, behind_ns=5_000 * MS)  # 5 s of frames, each handled 5 s after it was sent
    ph = [(t, hz) for stream, t, hz in sink.rates if stream == "ph/joints"]
    assert len(ph) == 4  # at 1, 2, 3 and 4 s of the logger's clock
    assert all(abs(hz - 1000.0) < 1.0 for _, hz in ph)


def test_rates_are_tried_again_a_little_later_not_at_every_message(monkeypatch) -> None:
    node = MetricsNode(Keys("rates"), {}, "paradigmatic")
    node.attach_viewer(RateSink())
    tries = []
    monkeypatch.setattr(node, "log_rates", lambda now_ns: tries.append(now_ns) or False)
    _feed(node, 3000, behind_ns=0)  # 3 s of messages, and never a rate to show
    assert len(tries) == round(2000 * MS / metrics_node.RATE_RETRY_NS)  # from 1 s to the last frame: every 0.1 s
