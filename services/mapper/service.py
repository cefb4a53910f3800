"""The mapper service: `MapperNode` (shared/nodes/mapper.py) on Zenoh keys; its options are in __init__.py."""

from __future__ import annotations

import argparse
import os
import threading
import time
from collections.abc import Mapping

import zenoh

from shared.core.errors import MessageError
from shared.core.hand_rates import checked_rate, hand_rates_from
from shared.models.hands.registry import load_config
from shared.nodes.base import Envelope
from shared.nodes.mapper import MapperConfig, MapperNode, parse_overrides
from shared.runtime.service import ServiceContext
from shared.wire.messages import Control, HandJoints, JointCommand, decode
from shared.wire.transport.channels import Newest, Outlet
from shared.wire.transport.keys import PH_JOINTS

# PH frames waiting to be mapped, at most, mapped oldest first unless outdated (`MapperNode.outdated`); a frame
# pushed out of them is superseded (skipped, counted). Keeping only the newest left 3-5 % of a 1 kHz session's
# frames unmapped: a source tick that wakes late sends two frames back to back (its schedule is absolute), and a
# mapper thread that the two cores left waiting for a millisecond finds two or three.
FRAME_BACKLOG = 4


def config_from(args: argparse.Namespace, environ: Mapping[str, str] = os.environ) -> MapperConfig:
    overrides = parse_overrides(args.param)
    if args.mode:
        overrides["mode"] = args.mode
    max_rate = args.max_rate
    if max_rate is None:  # the graph's per-hand rates name hands as their configs do
        max_rate = hand_rates_from(environ).get(load_config(args.hand).name)
    else:
        checked_rate(max_rate, f"--max-rate {max_rate:g}")
    return MapperConfig(args.hand, args.primary, overrides, round(args.stale_after * 1e6), max_rate)


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    node = MapperNode(config_from(args), ctx.rejections, ctx.log, clock=time.time_ns)
    mapper = node.session.mapper
    cached = mapper.workspace_from_cache
    ctx.log.info(
        "mapping %s → %s, mode %s%s%s",
        mapper.primary.name,
        mapper.target.name,
        mapper.params.mode,
        "" if cached is None else f" (workspace {'cached' if cached else 'built'})",
        "" if node.rate is None else f", at most {node.config.max_rate_hz:g} frames/s",
    )
    command_key = ctx.keys.command(node.hand.name)
    commands = Outlet(ctx.session, command_key, ctx.name, latest_value=True)
    infos = Outlet(ctx.session, ctx.keys.mapping(node.hand.name), ctx.name, latest_value=False)
    frames = Newest(ctx.session, ctx.keys.ph_joints, FRAME_BACKLOG)
    # A standby keeps the live mapper's newest command (in Zenoh's ring: no Python per command) to go on from it.
    predecessor = Newest(ctx.session, command_key) if ctx.standby is not None else None
    if not ctx.take_over():
        return
    if predecessor is not None:
        last = predecessor.newest()
        predecessor.undeclare()
        try:
            resumed = last is not None and node.resume_from(decode(last, JointCommand))
        except MessageError as exc:  # (not the live mapper's: someone else's bytes on its key)
            ctx.rejections.reject(exc, "predecessor command")
            resumed = False
        ctx.log.info("going on from %s", "the predecessor's last command" if resumed else "no command (none came)")
    ctx.counters["stale_holds"] = lambda: node.stale_holds
    ctx.counters["other_publishers"] = lambda: node.other_publishers
    ctx.counters["superseded_frames"] = lambda: node.check.sequence.gaps  # PH frames a newer one replaced
    ctx.counters["decimated_frames"] = lambda: node.decimated  # PH frames --max-rate left unmapped
    ctx.counters["commands_published"] = lambda: commands.stamper.seq
    ctx.counters["mapping_published"] = lambda: infos.stamper.seq
    ctx.counters["predecessor_frames"] = lambda: node.predecessor_mapped  # PH frames its predecessor had mapped
    outlets = {ctx.keys.stream(commands.key): commands, ctx.keys.stream(infos.key): infos}
    lock = threading.Lock()  # the mapping thread and the stale watchdog both drive the node

    def map_frames(frames: Newest) -> None:
        try:
            for batch in frames.batches():  # blocked in the receive of the next frames until the session closes
                inputs = []
                for payload in batch:
                    try:
                        inputs.append(Envelope(PH_JOINTS, decode(payload, HandJoints)))
                    except MessageError as exc:
                        ctx.rejections.reject(exc, "ph frame")
                with lock:
                    for out in node.step(inputs, time.time_ns()):
                        outlets[out.stream].put(out.message)
        except zenoh.ZError:  # publishing while the session closes at shutdown
            pass
        ctx.log.info(
            "published %d commands; %d PH frames superseded before mapping, %d left unmapped by --max-rate; "
            "rejected %s",
            commands.stamper.seq,
            node.check.sequence.gaps,
            node.decimated,
            dict(ctx.rejections.counts) or "none",
        )

    def watch_staleness() -> None:
        period_s = min(node.config.stale_after_ns / 5e9, 0.01)
        while not ctx.stop.wait(period_s):
            with lock:
                try:
                    for out in node.step((), time.time_ns()):  # no frame: the held command, when one is due
                        outlets[out.stream].put(out.message)
                except zenoh.ZError:  # the session closes at shutdown
                    return

    ctx.subscribe(ctx.keys.control, Control, lambda msg, _: node.on_control(msg), "control")
    worker = threading.Thread(target=map_frames, args=(frames,), name="mapper")
    worker.start()
    threading.Thread(target=watch_staleness, name="stale-watchdog", daemon=True).start()
    ctx.ready()
    ctx.wait_for_stop()
    ctx.on_close.append(lambda: worker.join(5))
