"""The fixed-rate loop's phase lock: the ticks move to `lead` after the input's arrivals, the rate stays."""

from __future__ import annotations

import numpy as np
import pytest

from shared.core.pacing import PhaseLock, Ticker

PERIOD_NS = 1_000_000  # 1 kHz


def arrivals(ticker: Ticker, phase_ns: float, n: int, spread_ns: float = 0.0, seed: int = 0) -> list[int]:
    """`n` arrivals one period apart at `phase_ns` after the ticker's ticks (plus Gaussian noise)."""
    noise = np.random.default_rng(seed).normal(0.0, spread_ns, n) if spread_ns else np.zeros(n)
    return [int(ticker.start_ns + (k + 10) * PERIOD_NS + phase_ns + e) for k, e in enumerate(noise)]


def locked_phase(ticker: Ticker, lock: PhaseLock, phase_ns: float, rounds: int, spread_ns: float = 0.0) -> float:
    """Feed arrivals that keep their absolute times while the ticks move; return where they end up in phase."""
    start = ticker.start_ns
    for r in range(rounds):
        batch = arrivals(ticker, phase_ns - (ticker.start_ns - start), 10, spread_ns, seed=r)
        ticker.shift(lock.correction_ns(ticker, batch))
    return (phase_ns - (ticker.start_ns - start)) % PERIOD_NS


@pytest.mark.parametrize("phase_us", [0.0, 300.0, 600.0, 950.0])
def test_the_ticks_settle_lead_after_the_arrivals(phase_us: float) -> None:
    ticker, lock = Ticker(1000.0), PhaseLock(lead_ns=150_000, max_step_ns=50_000)
    final = locked_phase(ticker, lock, phase_us * 1e3, rounds=200, spread_ns=20_000)
    # Arrivals end 150 µs before a tick, i.e. at phase 850 µs; the noise of 10 arrivals leaves a few µs.
    assert abs(final - (PERIOD_NS - 150_000)) < 15_000
    assert lock.arrival_lead_ns == pytest.approx(150_000, abs=15_000)


def test_each_adjustment_is_bounded_and_half_the_error() -> None:
    ticker, lock = Ticker(1000.0), PhaseLock(lead_ns=0, max_step_ns=50_000)
    assert lock.correction_ns(ticker, arrivals(ticker, 400_000, 10)) == 50_000  # error 400 µs: the bound
    assert lock.correction_ns(ticker, arrivals(ticker, 60_000, 10)) == 30_000  # error 60 µs: half of it
    assert lock.correction_ns(ticker, arrivals(ticker, 940_000, 10)) == -30_000  # the short way round
    assert lock.correction_ns(ticker, []) == 0


def test_too_few_arrivals_wait_for_more() -> None:
    """400 Hz input into a 1 kHz loop alternates between two opposite phases: any two arrivals judged alone could
    look concentrated, eight together do not."""
    ticker, lock = Ticker(1000.0), PhaseLock(lead_ns=0, max_step_ns=50_000, min_arrivals=8)
    alternating = [int(ticker.start_ns + 100_000 + k * 2_500_000) for k in range(1, 9)]
    assert lock.correction_ns(ticker, alternating[:2]) == 0  # too few to judge
    assert lock.correction_ns(ticker, alternating[2:]) == 0  # all eight: phases 100 and 600 µs in turn
    assert lock.arrival_lead_ns is None
    assert lock.correction_ns(ticker, arrivals(ticker, 300_000, 8)) == 50_000  # steady input locks


def test_input_spread_over_the_period_moves_nothing() -> None:
    ticker, lock = Ticker(1000.0), PhaseLock(lead_ns=150_000, max_step_ns=50_000)
    # 300 Hz input into a 1 kHz loop: the arrivals' phases cycle through the period.
    spread = [int(ticker.start_ns + k * 1e9 / 300) for k in range(1, 31)]
    assert lock.correction_ns(ticker, spread) == 0
    assert lock.arrival_lead_ns is None


def test_the_rate_stays_exact() -> None:
    ticker = Ticker(1000.0)
    due_before = ticker.start_ns + 100 * PERIOD_NS
    ticker.shift(-40_000)
    assert ticker.start_ns + 100 * PERIOD_NS == due_before - 40_000
    assert ticker.period_ns == PERIOD_NS
    assert ticker.phase_ns(ticker.start_ns + 3 * PERIOD_NS + 7) == 7
