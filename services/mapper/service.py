"""The mapper service: `MapperNode` (shared/nodes/mapper.py) on Zenoh keys; its options are in __init__.py."""

from __future__ import annotations

import argparse
import os
import threading
import time
from collections.abc import Mapping
from typing import TYPE_CHECKING

import zenoh

from shared.core.errors import MessageError
from shared.core.hand_rates import checked_rate, hand_rates_from
from shared.core.sides import hand_sides_from
from shared.models.hands.registry import PRIMARY_BY_SIDE, load_config
from shared.nodes.base import Envelope
from shared.nodes.mapper import MapperConfig, MapperNode, parse_overrides
from shared.runtime.service import ServiceContext
from shared.wire.messages import Control, HandJoints, JointCommand, decode
from shared.wire.transport.channels import Newest, Outlet
from shared.wire.transport.keys import ph

if TYPE_CHECKING:
    from services.mapper.ros2_keys import Ros2Keys

# PH frames waiting to be mapped, at most, mapped oldest first unless outdated (`MapperNode.outdated`); a frame
# pushed out of them is superseded (skipped, counted). Keeping only the newest left 3-5 % of a 1 kHz session's
# frames unmapped: a source tick that wakes late sends two frames back to back (its schedule is absolute), and a
# mapper thread that the two cores left waiting for a millisecond finds two or three.
FRAME_BACKLOG = 4


class RosToo:
    """The command outlet with `--ros2-keys`: each command on handmap's key first, then on rmw_zenoh's."""

    def __init__(self, commands: Outlet, ros2: Ros2Keys):
        self.commands, self.ros2 = commands, ros2

    def put(self, message: JointCommand) -> None:
        self.commands.put(message)
        self.ros2.put(message)


def config_from(args: argparse.Namespace, environ: Mapping[str, str] = os.environ) -> MapperConfig:
    overrides = parse_overrides(args.param)
    if args.mode:
        overrides["mode"] = args.mode
    config = load_config(args.hand)
    max_rate = args.max_rate
    if max_rate is None:  # the graph's per-hand rates name hands as their configs do
        max_rate = hand_rates_from(environ).get(config.name)
    else:
        checked_rate(max_rate, f"--max-rate {max_rate:g}")
    side = args.side or hand_sides_from(environ).get(config.name, config.side)
    primary = args.primary or PRIMARY_BY_SIDE[side]
    return MapperConfig(args.hand, primary, overrides, round(args.stale_after * 1e6), max_rate, side)


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    node = MapperNode(config_from(args), ctx.rejections, ctx.log, clock=time.time_ns)
    mapper = node.session.mapper
    cached = mapper.workspace_from_cache
    frames_stream = ph(node.config.side, "joints")
    ctx.log.info(
        "mapping %s (%s) → %s, mode %s%s%s",
        mapper.primary.name,
        frames_stream,
        mapper.target.name,
        mapper.params.mode,
        "" if cached is None else f" (workspace {'cached' if cached else 'built'})",
        "" if node.rate is None else f", at most {node.config.max_rate_hz:g} frames/s",
    )
    command_key = ctx.keys.command(node.hand.name)
    commands = Outlet(ctx.session, command_key, ctx.name, latest_value=True)
    infos = Outlet(ctx.session, ctx.keys.mapping(node.hand.name), ctx.name, latest_value=False)
    frames = Newest(ctx.session, ctx.keys.key(frames_stream), FRAME_BACKLOG)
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
    outlets: dict[str, Outlet | RosToo] = {ctx.keys.stream(commands.key): commands, ctx.keys.stream(infos.key): infos}
    if args.ros2_keys:  # (imported only then: a mapper without the option loads nothing of it)
        from services.mapper.ros2_keys import Ros2Keys

        ros2 = Ros2Keys(ctx.session, args, node.config.primary, ctx.rejections)
        outlets[ctx.keys.stream(commands.key)] = RosToo(commands, ros2)
        ctx.counters["ros2_keys_published"] = lambda: ros2.publisher.seq
        ctx.log.info("commands also on rmw_zenoh's %s (ROS 2 topic %s)", ros2.publisher.key, ros2.publisher.spec.topic)
    lock = threading.Lock()  # the mapping thread and the stale watchdog both drive the node

    def map_frames(frames: Newest) -> None:
        try:
            for batch in frames.batches():  # blocked in the receive of the next frames until the session closes
                inputs = []
                for payload in batch:
                    try:
                        inputs.append(Envelope(frames_stream, decode(payload, HandJoints)))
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
