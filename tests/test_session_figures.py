"""A recording's figures computed again offline (`handmap sessions summary`): the metrics node in lock-step beside a
node that plays the recording gives the figures the same node gives fed the messages one by one, as live."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from shared.apps.session_figures import session_figures
from shared.nodes.metrics import SCORE_RATE_HZ, MetricsNode
from shared.wire.recording.reader import iter_recorded
from shared.wire.transport.keys import Keys

EXAMPLE = Path(__file__).resolve().parents[1] / "recordings" / "example" / "session.mcap"


def close(a, b) -> bool:
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(close(a[k], b[k]) for k in a)
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-12, abs=1e-12)
    return a == b


def test_the_offline_figures_are_the_live_nodes() -> None:
    offline = session_figures(EXAMPLE)
    records = list(iter_recorded(EXAMPLE))
    live = MetricsNode(
        Keys(records[0].topic.split("/")[1]),
        {"ph/joints": 200.0},
        "paradigmatic",
        hands=["allegro"],
        score_rate_hz=SCORE_RATE_HZ,
        mode="workspace",
    )
    for r in records:
        live.on_message(r.topic, r.data, r.log_time_ns)
    expected = live.summary({"mcap": str(EXAMPLE)})
    assert offline["rates_hz"]["ph/joints"]["messages"] == 400 and offline["mapping"]["allegro"]["index"]
    for field in ("latency_us", "rates_hz", "drops", "rejected", "mapping"):
        assert close(offline[field], expected[field]), field
