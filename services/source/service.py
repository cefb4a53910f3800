"""The source service: `SourceNode` (shared/nodes/source.py) ticking on a real clock, a recording's PH frames
replayed, or a person's keypoints fitted (`--input`, keypoint_input.py); its options are in __init__.py."""

from __future__ import annotations

import argparse
import os
import threading
import time
from collections.abc import Mapping
from pathlib import Path

from services.source.ph_out import PHOut, published_counter
from shared.core.errors import ParameterError
from shared.core.pacing import Ticker
from shared.core.sides import SIDES, hand_sides_from
from shared.models.hands import HandKinematics, load_hand
from shared.models.hands.registry import primary_for_side
from shared.nodes.replay import ReplayNode
from shared.nodes.source import SourceConfig, SourceNode
from shared.runtime.service import ServiceContext
from shared.wire.messages import Control, HandJoints, HandState
from shared.wire.recording.reader import iter_recorded
from shared.wire.transport.keys import ph, ph_key_side


def config_from(args: argparse.Namespace, environ: Mapping[str, str] = os.environ) -> SourceConfig:
    return SourceConfig(
        args.hand,
        args.scenario,
        args.rate,
        args.noise,
        args.seed,
        args.once,
        args.paused,
        args.play_seconds,
        args.sides,
        hand_sides_from(environ),
    )


def side_outlets(ctx: ServiceContext, hand: HandKinematics, sides: tuple[str, ...]) -> dict[str, PHOut]:
    """Each side's PH outputs by its frames' stream, and its `frames_published` counter (the left's
    `frames_published_left`: the right PH's counter keeps its name)."""
    outlets = {}
    given = hand
    for side in sides:
        out = PHOut(ctx, primary_for_side(given, side), side)
        outlets[ph(side, "joints")] = out
        ctx.counters[published_counter(side)] = out.published
    return outlets


def replay(ctx: ServiceContext, args: argparse.Namespace, hand: HandKinematics) -> None:
    """Republish a recording's PH frames, each side's on its own key (a recording from before two sides has the
    right PH's alone), with their recorded timing (divided by --speed), freshly stamped."""
    by_side: dict[str, list[HandJoints]] = {}
    for record in iter_recorded(Path(args.replay)):
        found = ph_key_side(record.topic)
        if found is not None and found[1] == "joints":
            by_side.setdefault(found[0], []).append(HandJoints.FromString(record.data))
    if not by_side:
        raise ParameterError(f"{args.replay}: no primary-hand frames recorded")
    sides = tuple(side for side in SIDES if side in by_side)
    outlets = side_outlets(ctx, hand, sides)
    node = ReplayNode([f for side in sides for f in by_side[side]], args.speed, args.loop)
    for side in sides:
        first = by_side[side][0]
        if first.hand != outlets[ph(side, "joints")].transforms.hand.name:
            ctx.log.warning("no %s PH link transforms: the frames are of %r, --hand is %r", side, first.hand, args.hand)
    ctx.ready()
    ctx.log.info(
        "replaying %s (%.1f s) at %gx",
        ", ".join(f"{len(by_side[side])} {side} PH frames" for side in sides),
        node.duration_s,
        args.speed,
    )
    while (due := node.next_due_ns()) is not None:
        wait = (due - time.monotonic_ns()) / 1e9
        if wait > 0 and ctx.stop.wait(wait):
            break
        for out in node.step((), time.monotonic_ns()):
            outlets[out.stream].put(out.message)
    ctx.log.info("replay done: %s", ", ".join(f"{s} {o.stamper.seq} frames" for s, o in outlets.items()))


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    if args.input:
        if args.replay:
            raise ParameterError("--input and --replay: give one source of PH frames")
        from services.source.keypoint_input import serve_keypoints

        serve_keypoints(ctx, args)
        return
    if args.replay:
        replay(ctx, args, load_hand(args.hand))
        return
    node = SourceNode(config_from(args), ctx.rejections, ctx.log)
    outlets = side_outlets(ctx, load_hand(args.hand), tuple(node.players))
    ctx.log.info("playing %s", ", ".join(f"the {p.side} PH {p.scenario}" for p in node.players.values()))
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
            outlets[out.stream].put(out.message)
    # The subscribers go with the session's close, which run_service bounds in time.
    published = ", ".join(f"{o.stamper.seq} on {stream}" for stream, o in outlets.items())
    ctx.log.info("published %s frames, %d late ticks", published, ticker.late)
