"""The source service's process body; its options are in services/source/__init__.py."""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

import numpy as np

from shared.errors import HandmapError, MessageError, ParameterError
from shared.hands import load_hand
from shared.human.motions import MOTIONS, make_motion
from shared.messages import Control, HandJoints, HandState, decode
from shared.recording.reader import iter_recorded
from shared.runtime.pacing import Ticker
from shared.runtime.service import ServiceContext
from shared.transport.channels import Outlet

FEEDBACK_SCENARIOS = ("sphere", "cylinder")


class Feedback:
    """Which PH fingers to hold because the target-hand finger they drive touches the scenario's object.

    A TH finger is matched to its PH finger through the TH's hand config (`finger.source`), so hands whose finger
    names differ from the PH's hold the right finger."""

    def __init__(self, finger_names: tuple[str, ...]):
        self.finger_names = set(finger_names)
        self.held: set[str] = set()
        self.lock = threading.Lock()
        self._sources: dict[str, dict[str, str]] = {}  # TH hand -> TH finger -> PH finger

    def _sources_of(self, hand: str) -> dict[str, str]:
        if hand not in self._sources:
            config = load_hand(hand).config
            self._sources[hand] = {f.name: f.source for f in config.fingers}
        return self._sources[hand]

    def on_state(self, state: HandState) -> None:
        try:
            sources = self._sources_of(state.hand)
        except HandmapError:  # a hand this machine does not know: nothing to hold by
            return
        touching = {
            sources[f.finger]
            for f in state.fingers
            if f.finger in sources and any(t not in sources for t in f.touching)
        }
        touching &= self.finger_names
        if touching - self.held:
            with self.lock:
                self.held |= touching

    def reset(self) -> None:
        with self.lock:
            self.held.clear()


def replay(ctx: ServiceContext, args: argparse.Namespace, outlet: Outlet) -> None:
    """Republish a recording's PH frames with their recorded timing (divided by --speed), freshly stamped."""
    if not args.speed > 0:
        raise ParameterError(f"--speed {args.speed}: expected a positive factor")
    frames = [HandJoints.FromString(r.data) for r in iter_recorded(Path(args.replay)) if r.topic.endswith("/ph/joints")]
    if not frames:
        raise ParameterError(f"{args.replay}: no primary-hand frames recorded")
    first = frames[0].header.stamp_ns
    ctx.log.info(
        "replaying %d frames (%.1f s) at %gx", len(frames), (frames[-1].header.stamp_ns - first) / 1e9, args.speed
    )
    while not ctx.stop.is_set():
        start = time.monotonic_ns()
        for frame in frames:
            due = start + (frame.header.stamp_ns - first) / args.speed
            wait = (due - time.monotonic_ns()) / 1e9
            if wait > 0 and ctx.stop.wait(wait):
                break
            message = HandJoints()
            message.CopyFrom(frame)
            outlet.put(message)
        if not args.loop:
            break
    ctx.log.info("replay done: %d frames published", outlet.stamper.seq)


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    outlet = Outlet(ctx.session, ctx.keys.ph_joints, ctx.name, latest_value=False)
    ctx.counters["frames_published"] = lambda: outlet.stamper.seq
    if args.replay:
        ctx.ready()
        replay(ctx, args, outlet)
        return
    if not 0 < args.rate <= 2000:
        raise ParameterError(f"--rate {args.rate}: expected 0 < rate ≤ 2000 Hz")
    ph = load_hand(args.hand)
    rng = np.random.default_rng(args.seed)
    feedback = Feedback(ph.config.finger_names)
    state = {"scenario": args.scenario, "running": not args.paused}
    motion = make_motion(args.scenario, ph)
    ticker = Ticker(args.rate)
    changed = threading.Event()

    def on_control(sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), Control)
        except MessageError as exc:
            ctx.rejections.reject(exc, "control")
            return
        if msg.action == Control.START:
            if msg.scenario and msg.scenario not in MOTIONS:
                ctx.rejections.reject(MessageError("unknown_scenario", f"START of {msg.scenario!r}"), "control")
                return
            state["scenario"] = msg.scenario or state["scenario"]
            state["running"] = True
            changed.set()
        elif msg.action == Control.STOP:
            state["running"] = False

    def on_state(sample) -> None:
        try:
            feedback.on_state(decode(sample.payload.to_bytes(), HandState))
        except MessageError as exc:
            ctx.rejections.reject(exc, "state")

    ctx.session.declare_subscriber(ctx.keys.control, on_control)
    ctx.session.declare_subscriber(ctx.keys.all_th("state"), on_state)
    ctx.ready()
    ticker.restart()
    held_q: dict[str, np.ndarray] = {}
    t0 = 0.0
    while ticker.wait(ctx.stop):
        if changed.is_set():
            changed.clear()
            motion = make_motion(state["scenario"], ph)
            feedback.reset()
            held_q.clear()
            t0 = ticker.elapsed_s
        if not state["running"]:
            t0 += ticker.period_ns / 1e9
            continue
        t = ticker.elapsed_s - t0
        if not args.once and motion.duration > 0:
            t %= motion.duration
        q = motion(t)
        if state["scenario"] in FEEDBACK_SCENARIOS:
            for finger in feedback.held:
                idx = ph.finger_joint_index[finger]
                held_q.setdefault(finger, q[idx].copy())
                q[idx] = held_q[finger]
        if args.noise > 0:
            q = ph.clamp(q + rng.normal(0.0, args.noise, q.shape))
        outlet.put(HandJoints(hand=ph.name, positions=q.tolist(), scenario=state["scenario"], scenario_time_s=t))
    # The subscribers go with the session's close, which run_service bounds in time.
    ctx.log.info("published %d frames, %d late ticks", outlet.stamper.seq, ticker.late)
