"""The source service: `SourceNode` (shared/nodes/source.py) ticking on a real clock, a recording's PH frames
replayed, or a person's keypoints fitted (`--input`, keypoint_input.py); its options are in __init__.py."""

from __future__ import annotations

import argparse
import threading
import time
from pathlib import Path

from services.source.ph_out import PHOut
from shared.core.errors import ParameterError
from shared.core.pacing import Ticker
from shared.models.hands import load_hand
from shared.nodes.replay import ReplayNode
from shared.nodes.source import SourceConfig, SourceNode
from shared.runtime.service import ServiceContext
from shared.wire.messages import Control, HandJoints, HandState
from shared.wire.recording.reader import iter_recorded


def config_from(args: argparse.Namespace) -> SourceConfig:
    return SourceConfig(
        args.hand, args.scenario, args.rate, args.noise, args.seed, args.once, args.paused, args.play_seconds
    )


def replay(ctx: ServiceContext, args: argparse.Namespace, outlet: PHOut) -> None:
    """Republish a recording's PH frames with their recorded timing (divided by --speed), freshly stamped."""
    frames = [HandJoints.FromString(r.data) for r in iter_recorded(Path(args.replay)) if r.topic.endswith("/ph/joints")]
    if not frames:
        raise ParameterError(f"{args.replay}: no primary-hand frames recorded")
    node = ReplayNode(frames, args.speed, args.loop)
    if frames[0].hand != outlet.transforms.hand.name:
        ctx.log.warning("no PH link transforms: the frames are of %r, --hand is %r", frames[0].hand, args.hand)
    ctx.log.info("replaying %d frames (%.1f s) at %gx", len(frames), node.duration_s, args.speed)
    while (due := node.next_due_ns()) is not None:
        wait = (due - time.monotonic_ns()) / 1e9
        if wait > 0 and ctx.stop.wait(wait):
            break
        for out in node.step((), time.monotonic_ns()):
            outlet.put(out.message)
    ctx.log.info("replay done: %d frames published", outlet.stamper.seq)


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    if args.input:
        if args.replay:
            raise ParameterError("--input and --replay: give one source of PH frames")
        from services.source.keypoint_input import serve_keypoints

        serve_keypoints(ctx, args)
        return
    node = None if args.replay else SourceNode(config_from(args), ctx.rejections, ctx.log)
    outlet = PHOut(ctx, load_hand(args.hand) if node is None else node.hand)
    ctx.counters["frames_published"] = lambda: outlet.stamper.seq
    if node is None:
        ctx.ready()
        replay(ctx, args, outlet)
        return
    lock = threading.Lock()  # controls and states arrive on Zenoh's threads, ticks on this one

    def locked(handler):
        def call(message, _received_ns: int) -> None:
            with lock:
                handler(message)

        return call

    ctx.counters["scenario_done"] = lambda: int(node.done)
    ctx.subscribe(ctx.keys.control, Control, locked(node.on_control), "control")
    ctx.subscribe(ctx.keys.all_th("state"), HandState, locked(node.on_state), "state")
    ctx.ready()
    ticker = Ticker(node.config.rate_hz)
    ctx.counters["late_ticks"] = lambda: ticker.late
    while ticker.wait(ctx.stop):
        with lock:  # (controls and states reach the node as they arrive: on_control, on_state)
            frames = list(node.step((), time.time_ns()))
        for out in frames:
            outlet.put(out.message)
    # The subscribers go with the session's close, which run_service bounds in time.
    ctx.log.info("published %d frames, %d late ticks", outlet.stamper.seq, ticker.late)
