"""The sim service: `SimNode` (shared/nodes/sim.py) ticking on a real clock; its options are in __init__.py."""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Mapping

from shared.core.errors import ParameterError
from shared.core.hand_rates import checked_rate, hand_rates_from
from shared.core.pacing import Ticker
from shared.core.sides import hand_sides_from
from shared.models.hands.registry import load_config
from shared.nodes.sim import SimConfig, SimNode
from shared.runtime.service import ServiceContext
from shared.wire.messages import Control, JointCommand
from shared.wire.transport.channels import Outlet


def command_rate(args: argparse.Namespace, environ: Mapping[str, str]) -> float | None:
    """--command-rate, else the graph's rate for this hand: its HANDMAP_HAND_RATES entry (by its config's name, as
    the mapper reads it), else the source's HANDMAP_RATE; None when neither says."""
    if args.command_rate is not None:
        return checked_rate(args.command_rate, f"--command-rate {args.command_rate:g}")
    rate = hand_rates_from(environ).get(load_config(args.hand).name)
    source_rate = environ.get("HANDMAP_RATE")
    if rate is None and source_rate:
        try:
            rate = float(source_rate)
        except ValueError:
            raise ParameterError(f"HANDMAP_RATE {source_rate!r} is not a number of Hz") from None
        checked_rate(rate, f"HANDMAP_RATE {source_rate!r}")
    return rate


def config_from(args: argparse.Namespace, environ: Mapping[str, str] = os.environ) -> SimConfig:
    hand = load_config(args.hand)
    return SimConfig(
        hand=args.hand,
        physics_rate_hz=args.physics_rate,
        state_rate_hz=args.state_rate,
        scenario=args.scenario,
        position_gain=args.position_gain,
        velocity_gain=args.velocity_gain,
        gui=args.gui,
        phase_lead_ns=None if args.phase_lead_us < 0 else round(args.phase_lead_us * 1e3),
        stale_after_ns=round(args.stale_after * 1e6),
        link_poses=True,  # for the TF tree on the tf key
        link_poses_rate_hz=args.tf_rate,
        mode=args.mode,
        command_rate_hz=command_rate(args, environ),
        side=hand_sides_from(environ).get(hand.name, hand.side),  # the PH side it follows: its scenario's object
    )


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    config = config_from(args)
    # The ticks run on the clock of the commands' receive times, so that the phase lock compares like with like.
    ticker = Ticker(config.tick_rate_hz, clock=time.time_ns)
    node = SimNode(config, ctx.rejections, ctx.log, schedule=ticker)
    state_out = Outlet(ctx.session, ctx.keys.state(node.hand.name), ctx.name, latest_value=False)
    # The link transforms are for viewers: dropped rather than queued, so a congested viewer's link can never hold
    # the physics loop (or its stop) in a put. The state stays reliable: its receipts are the end-to-end figures.
    tf_out = Outlet(ctx.session, ctx.keys.tf(node.hand.name), ctx.name, latest_value=True)
    outlets = {ctx.keys.stream(state_out.key): state_out, ctx.keys.stream(tf_out.key): tf_out}
    ctx.counters["other_publishers"] = lambda: node.inbox.other_publishers
    ctx.subscribe(ctx.keys.command(node.hand.name), JointCommand, node.on_command, "command")
    ctx.subscribe(ctx.keys.control, Control, lambda msg, _: node.on_control(msg), "control")
    rate = config.command_rate_hz
    ctx.log.info(
        "physics at %g Hz, %d step(s) a tick at %g Hz (commands %s)",
        config.physics_rate_hz,
        config.steps_per_tick,
        config.tick_rate_hz,
        "at an unknown rate" if rate is None else f"at {rate:g} Hz",
    )
    ctx.ready()
    try:
        ticker.restart()
        while ticker.wait(ctx.stop):
            for out in node.step((), time.time_ns()):  # (commands reach the node as they arrive, on_command)
                if isinstance(out.message, bytes):
                    outlets[out.stream].put_raw(out.message)
                else:
                    outlets[out.stream].put(out.message)
    finally:
        node.close()  # the subscribers go with the session's close, which run_service bounds in time
    ctx.log.info(
        "%d physics steps, %d late ticks; phase lock: %s; rejected %s",
        node.steps,
        ticker.late,
        node.phase_report(),
        dict(ctx.rejections.counts) or "none",
    )
