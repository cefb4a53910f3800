"""The observers' copy of the command-rate streams: which keys are batched, and a real Zenoh session carrying an
`Outlet`'s messages to a `QueuedObserver` in batches, every message once, in order, on its own key; a malformed
batch rejected whole. One session in process (its own subscribers receive its puts), no router."""

from __future__ import annotations

import threading

import pytest
import zenoh

from shared.nodes.base import Rejections
from shared.runtime.observer import QueuedObserver
from shared.wire.messages import HandJoints, HandState, MessageBatch, decode
from shared.wire.transport.channels import BATCH_MAX_BYTES, Outlet, unbatch
from shared.wire.transport.config import ZenohSettings
from shared.wire.transport.keys import BATCHED_STREAMS, Keys, batch_key, unbatched_key

KEYS = Keys("batches")
WAIT_S = 30.0  # liveness only: how long a message may take on a machine loaded to the hilt


def test_the_command_rate_streams_are_batched_and_every_other_stream_observed_directly() -> None:
    for key in (KEYS.ph_joints, KEYS.command("allegro"), KEYS.mapping("allegro")):
        batched = batch_key(key)
        assert batched is not None and batched.startswith(f"{KEYS.prefix}/batch/")
        assert unbatched_key(batched) == key
    for key in (KEYS.ph_keypoints, KEYS.ph_fit, KEYS.state("allegro"), KEYS.tf("allegro"), KEYS.control):
        assert batch_key(key) is None
        assert f"{KEYS.prefix}/{key.removeprefix(KEYS.prefix + '/').replace('allegro', '*')}" in KEYS.observed
    assert KEYS.observed[0] == f"{KEYS.prefix}/batch/**"
    assert not {f"{KEYS.prefix}/{s}" for s in BATCHED_STREAMS} & set(KEYS.observed), "a batched stream twice"
    assert set(KEYS.observed) - set(KEYS.observed_without_transforms) == {
        f"{KEYS.prefix}/ph/tf",
        f"{KEYS.prefix}/ph/left/tf",  # (each PH side's tree)
        f"{KEYS.prefix}/th/*/tf",
    }
    assert KEYS.message_type(f"{KEYS.prefix}/batch/ph/joints") is None  # subscribers of everything skip batches
    assert unbatched_key(KEYS.ph_joints) is None


class Collected:
    def __init__(self) -> None:
        self.items: list[tuple[str, bytes]] = []
        self._cond = threading.Condition()

    def __call__(self, key: str, payload: bytes, _received_ns: int) -> None:
        with self._cond:
            self.items.append((key, payload))
            self._cond.notify_all()

    def wait_until(self, arrived) -> bool:
        with self._cond:
            return self._cond.wait_for(lambda: arrived(self.items), WAIT_S)

    def wait_for(self, n: int) -> bool:
        return self.wait_until(lambda items: len(items) >= n)


@pytest.fixture
def session():
    with zenoh.open(ZenohSettings(mode="peer", listen=["tcp/127.0.0.1:0"]).build()) as s:
        yield s


def test_an_outlets_messages_reach_the_observer_once_each_in_order_on_their_own_key(session) -> None:
    got, rejections = Collected(), Rejections()
    observer = QueuedObserver(session, KEYS.observed, got, rejections)
    observer.start()
    frames = Outlet(session, KEYS.ph_joints, "source", latest_value=False)
    states = Outlet(session, KEYS.state("allegro"), "sim-allegro", latest_value=False)
    sent = [frames.put(HandJoints(hand="paradigmatic", positions=[0.01 * i] * 20)) for i in range(250)]
    states.put(HandState(hand="allegro", positions=[0.0] * 16))
    # No flush: the last batch goes when the stream has been quiet for a batch period (the flusher thread).
    assert got.wait_for(251), f"{len(got.items)} of 251 messages arrived"
    observer.stop()
    ph = [payload for key, payload in got.items if key == KEYS.ph_joints]
    assert ph == sent
    assert [decode(p, HandJoints).header.seq for p in ph] == list(range(1, 251))
    assert [key for key, _ in got.items].count(KEYS.state("allegro")) == 1
    assert observer.handled == 251 and rejections.total == 0


def test_a_large_burst_leaves_in_batches_under_the_size_bound(session) -> None:
    batches = Collected()
    sub = session.declare_subscriber(
        f"{KEYS.prefix}/batch/**", lambda s: batches(str(s.key_expr), s.payload.to_bytes(), 0)
    )
    frames = Outlet(session, KEYS.ph_joints, "source", latest_value=False)
    big = HandJoints(hand="paradigmatic", positions=[0.5] * 20, joint_names=[f"joint_{i:02d}" for i in range(20)])
    n = 3 * BATCH_MAX_BYTES // len(frames.put(big)) + 1
    for _ in range(n - 1):
        frames.put(big)
    frames.undeclare()  # sends the rest
    arrived = batches.wait_until(lambda items: sum(len(unbatch(p)) for _, p in items) >= n)
    sub.undeclare()
    assert arrived, f"{sum(len(unbatch(p)) for _, p in batches.items)} of {n} messages arrived"
    sizes = [len(p) for _, p in batches.items]
    assert len(sizes) >= 3
    assert max(sizes) <= BATCH_MAX_BYTES + 1024


def test_a_malformed_batch_is_rejected_whole_and_never_handed_on(session) -> None:
    got, rejections = Collected(), Rejections()
    observer = QueuedObserver(session, KEYS.observed, got, rejections)
    observer.start()
    session.put(f"{KEYS.prefix}/batch/ph/joints", b"\xff\xff not a batch")
    Outlet(session, KEYS.state("allegro"), "sim-allegro", latest_value=False).put(HandState(hand="allegro"))
    assert got.wait_for(1)
    observer.stop()
    assert [key for key, _ in got.items] == [KEYS.state("allegro")]
    assert rejections.counts == {"undecodable": 1}


def test_the_stop_hands_on_a_backlog_for_a_bounded_time_and_counts_the_rest(session) -> None:
    """A niced observer on a saturated machine can be far behind at its SIGTERM: what it cannot take before its
    drain time ends is counted as unhandled, so that it ends (with its file or summary) before the launcher's
    SIGKILL. Here the drain time is 0 and the worker is held in its first message until the stop has begun."""
    entered, release = threading.Event(), threading.Event()
    handled: list[str] = []

    def slow(key: str, _payload: bytes, _received_ns: int) -> None:
        handled.append(key)
        entered.set()
        release.wait()

    observer = QueuedObserver(session, KEYS.observed, slow, Rejections(), stop_drain_s=0.0)
    observer.start()
    states = Outlet(session, KEYS.state("allegro"), "sim-allegro", latest_value=False)
    for _ in range(50):
        states.put(HandState(hand="allegro"))
    assert entered.wait(WAIT_S)
    stopper = threading.Thread(target=observer.stop)
    stopper.start()
    assert observer._stopping.wait(WAIT_S)
    release.set()
    stopper.join()
    assert handled == [KEYS.state("allegro")]
    assert 1 <= observer.unhandled <= 49


def test_the_batches_go_before_the_states_that_name_their_messages(session) -> None:
    """A simulator state's receipts name commands of the batched streams: in a drain the batches come first, even
    from a backlog, so the metrics logger's joins (tip gaps while the PH tips touch, keyed by the receipts) find
    the frames. The worker is held in its first message while the backlog builds."""
    entered, release = threading.Event(), threading.Event()
    got = Collected()

    def held(key: str, payload: bytes, received_ns: int) -> None:
        got(key, payload, received_ns)
        entered.set()
        release.wait()

    observer = QueuedObserver(session, KEYS.observed, held, Rejections())
    observer.start()
    frame = HandJoints(hand="paradigmatic", positions=[0.0] * 20).SerializeToString()
    batch = MessageBatch(payloads=[frame]).SerializeToString()
    batches = f"{KEYS.prefix}/batch/ph/joints"
    session.put(batches, batch)
    assert entered.wait(WAIT_S)
    Outlet(session, KEYS.state("allegro"), "sim-allegro", latest_value=False).put(HandState(hand="allegro"))
    for _ in range(500):
        session.put(batches, batch)
    release.set()
    assert got.wait_for(502), f"{len(got.items)} of 502 messages handled"
    observer.stop()
    assert [key for key, _ in got.items].index(KEYS.state("allegro")) == 501
