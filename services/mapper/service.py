"""The mapper service's process body; its options are in services/mapper/__init__.py."""

from __future__ import annotations

import argparse
import json
import threading
import time

import zenoh

from shared.errors import HandmapError, MessageError
from shared.mapping import build_mapper
from shared.mapping.mapper import MappingSession
from shared.messages import Control, HandJoints, JointCommand, MappingInfo, decode
from shared.messages.checks import FrameCheck
from shared.runtime.service import ServiceContext
from shared.transport.channels import Newest, Outlet

STALE_REPEAT_S = 0.1  # while the input is stale, the held command is republished this often


def parse_overrides(items: list[str]) -> dict[str, object]:
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep:
            raise HandmapError(f"--param {item!r}: expected NAME=VALUE, e.g. r_in=0.02")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


class MapperLoop:
    def __init__(self, ctx: ServiceContext, args: argparse.Namespace):
        self.ctx, self.args = ctx, args
        self.overrides = parse_overrides(args.param)
        if args.mode:
            self.overrides["mode"] = args.mode
        self.session = MappingSession(build_mapper(args.primary, args.hand, self.overrides))
        self.check = FrameCheck(self.session.mapper.primary)
        self.hand = self.session.mapper.target
        keys = ctx.keys
        self.commands = Outlet(ctx.session, keys.command(self.hand.name), ctx.name, latest_value=True)
        self.info = Outlet(ctx.session, keys.mapping(self.hand.name), ctx.name, latest_value=False)
        self.pending_control: Control | None = None
        self._parameters_json = json.dumps(self.session.mapper.params.as_dict(), sort_keys=True)
        self.publish_lock = threading.Lock()  # the mapping thread and the stale watchdog both publish commands
        self.last_command: JointCommand | None = None
        self.last_frame_s = time.monotonic()
        self.stale = False
        self.stale_holds = 0
        ctx.counters["stale_holds"] = lambda: self.stale_holds

    def watch_staleness(self) -> None:
        """Hold the last command, marked stale, while no frame arrives for `--stale-after` ms."""
        limit = self.args.stale_after / 1e3
        last_repeat = 0.0
        while not self.ctx.stop.wait(min(limit / 5, 0.01)):
            now = time.monotonic()
            with self.publish_lock:
                if self.last_command is None or now - self.last_frame_s < limit:
                    continue
                if not self.stale:
                    self.stale, last_repeat = True, 0.0
                    self.stale_holds += 1
                    self.ctx.log.warning("no PH frame for %.0f ms: holding the last command", 1e3 * limit)
                if now - last_repeat >= STALE_REPEAT_S:
                    last_repeat = now
                    held = JointCommand()
                    held.CopyFrom(self.last_command)
                    held.stale = True
                    try:
                        self.commands.put(held)
                    except zenoh.ZError:  # the session closes at shutdown
                        return

    def on_control(self, sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), Control)
        except MessageError as exc:
            self.ctx.rejections.reject(exc, "control")
            return
        if msg.action == Control.SET_PARAMETERS and msg.hand in ("", self.hand.name):
            self.pending_control = msg

    def apply_control(self, msg: Control) -> None:
        overrides = dict(self.overrides)
        try:
            overrides.update(json.loads(msg.parameters_json or "{}"))
            if msg.mode:
                overrides["mode"] = msg.mode
            mapper = build_mapper(self.args.primary, self.hand.name, overrides)
        except (HandmapError, ValueError) as exc:
            self.ctx.rejections.reject(MessageError("parameters", str(exc)), "control")
            return
        self.overrides = overrides
        self.session = MappingSession(mapper)
        self._parameters_json = json.dumps(mapper.params.as_dict(), sort_keys=True)
        self.ctx.log.info("parameters now %s", self._parameters_json)

    def run(self, frames: Newest) -> None:
        for item in frames:
            if self.pending_control is not None:
                msg, self.pending_control = self.pending_control, None
                self.apply_control(msg)
            try:
                self.map_one(item.payload, item.received_ns)
            except zenoh.ZError:  # publishing while the session closes at shutdown
                break
        self.ctx.log.info(
            "published %d commands; %d PH frames superseded before mapping; rejected %s",
            self.commands.stamper.seq,
            self.check.sequence.gaps,
            dict(self.ctx.rejections.counts) or "none",
        )

    def map_one(self, payload: bytes, received_ns: int) -> None:
        try:
            frame = decode(payload, HandJoints)
            q_primary = self.check.check(frame, received_ns)
        except MessageError as exc:
            self.ctx.rejections.reject(exc, "ph frame")
            return
        result = self.session.step(q_primary, frame.header.stamp_ns)
        q = result.q
        if not ((q >= self.hand.lower) & (q <= self.hand.upper)).all():  # (NaN fails the comparison too)
            # Unreachable by construction; a last gate so that no bad command ever leaves this process.
            self.ctx.rejections.reject(MessageError("bad_command", f"mapper produced {q}"), "command")
            self.session.reset()
            return
        command = JointCommand(hand=self.hand.name, positions=q.tolist())
        lineage = command.lineage
        lineage.source_seq = frame.header.seq
        lineage.source_stamp_ns = frame.header.stamp_ns
        lineage.mapper_received_ns = received_ns
        lineage.mapper_compute_ns = result.compute_ns
        with self.publish_lock:
            if self.stale:
                self.stale = False
                self.ctx.log.info(
                    "PH frames back after %.0f ms: resuming", 1e3 * (time.monotonic() - self.last_frame_s)
                )
            self.last_frame_s = time.monotonic()
            self.commands.put(command)
            self.last_command = command
        info = MappingInfo(
            hand=self.hand.name,
            mode=self.session.mapper.params.mode,
            ik_iterations=result.iterations,
            converged=result.converged,
            compute_ns=result.compute_ns,
            primary_positions=frame.positions,
            parameters_json=self._parameters_json,
            primary_hand=frame.hand,
        )
        info.lineage.CopyFrom(lineage)
        # One tolist() per array rather than a float() per element: this runs on every frame, before the next one.
        rows = zip(
            self.session.mapper.fingers,
            result.k.tolist(),
            result.target_position.tolist(),
            result.position_residual.tolist(),
            result.orientation_residual.tolist(),
        )
        for finger, k, (x, y, z), position_residual, orientation_residual in rows:
            fm = info.fingers.add(
                finger=finger, k=k, position_residual_m=position_residual, orientation_residual_rad=orientation_residual
            )
            target = fm.target
            target.x, target.y, target.z = x, y, z
        self.info.put(info)


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    loop = MapperLoop(ctx, args)
    mapper = loop.session.mapper
    ctx.log.info(
        "mapping %s → %s, mode %s%s",
        mapper.primary.name,
        mapper.target.name,
        mapper.params.mode,
        ""
        if mapper.workspace_from_cache is None
        else f" (workspace {'cached' if mapper.workspace_from_cache else 'built'})",
    )
    ctx.session.declare_subscriber(ctx.keys.control, loop.on_control)
    # Mapping runs in its own thread, blocked in the receive of the newest frame; the main thread waits for the
    # stop signal, after which run_service closes the session and so ends the receive loop.
    worker = threading.Thread(target=loop.run, args=(Newest(ctx.session, ctx.keys.ph_joints),), name="mapper")
    worker.start()
    watchdog = threading.Thread(target=loop.watch_staleness, name="stale-watchdog", daemon=True)
    watchdog.start()
    ctx.ready()
    ctx.wait_for_stop()
    ctx.on_close.append(lambda: worker.join(5))
