"""The sim service's process body; its options are in services/sim/__init__.py."""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms

from shared.errors import MessageError
from shared.hands import load_hand
from shared.messages import CommandReceipt, Control, HandState, JointCommand, decode, finite_or_raise
from shared.messages.checks import SequenceCheck
from shared.runtime.pacing import PhaseLock, Ticker
from shared.runtime.service import ServiceContext
from shared.simulation import SimulatedHand, SimulationSettings
from shared.simulation.scenarios import grasp_object
from shared.transport.channels import Outlet


class CommandInbox:
    """Subscriber side of the command stream: checks each command, keeps the newest and a receipt of each."""

    def __init__(self, ctx: ServiceContext, hand):
        self.ctx, self.hand = ctx, hand
        self.lock = threading.Lock()
        self.newest: np.ndarray | None = None
        self.receipts: list[CommandReceipt] = []
        self.arrivals: list[int] = []  # monotonic receive times of the fresh commands since the last take
        self.sequence = SequenceCheck()
        self.last_received_ns = 0
        self.upstream_stale = False  # the newest command is the mapper's held one (its own input went stale)

    def __call__(self, sample) -> None:
        received_ns, arrived_ns = time.time_ns(), time.monotonic_ns()
        try:
            command = decode(sample.payload.to_bytes(), JointCommand)
            q = self._check(command)
        except MessageError as exc:
            self.ctx.rejections.reject(exc, "command")
            return
        with self.lock:
            self.newest = q
            self.last_received_ns = received_ns
            self.upstream_stale = command.stale
            if command.stale:  # a held command maps no new frame: no receipt, no latency figure
                return
            receipt = CommandReceipt(
                command_seq=command.header.seq, command_stamp_ns=command.header.stamp_ns, received_ns=received_ns
            )
            receipt.lineage.CopyFrom(command.lineage)
            self.receipts.append(receipt)
            self.arrivals.append(arrived_ns)

    def stale(self, now_ns: int, limit_ns: int) -> bool:
        """Whether the commands went stale: none for `limit_ns`, or the newest one is the mapper's held command."""
        with self.lock:
            return self.last_received_ns > 0 and (self.upstream_stale or now_ns - self.last_received_ns > limit_ns)

    def _check(self, command: JointCommand) -> np.ndarray:
        hand = self.hand
        if command.hand != hand.name:
            raise MessageError("unknown_hand", f"command for {command.hand!r}, this simulator runs {hand.name!r}")
        if len(command.positions) != hand.nq:
            raise MessageError("joint_count", f"{len(command.positions)} joint values, {hand.name} has {hand.nq}")
        finite_or_raise(command.positions, "positions")
        q = np.array(command.positions)
        if np.any(q < hand.lower - 1e-9) or np.any(q > hand.upper + 1e-9):
            i = int(np.flatnonzero((q < hand.lower - 1e-9) | (q > hand.upper + 1e-9))[0])
            raise MessageError("out_of_limits", f"{hand.joint_names[i]} = {q[i]:.4f} rad is outside its limits")
        self.sequence.check(command.header.publisher, command.header.seq)
        return q

    def take(self) -> tuple[np.ndarray | None, list[CommandReceipt]]:
        with self.lock:
            q, self.newest = self.newest, None
            receipts, self.receipts = self.receipts, []
        return q, receipts

    def take_arrivals(self) -> list[int]:
        with self.lock:
            arrivals, self.arrivals = self.arrivals, []
        return arrivals


def place_object(sim: SimulatedHand, scenario: str, log) -> None:
    sim.remove_objects()
    obj = grasp_object(scenario, sim.hand.name)
    if obj is not None:
        sim.add_object(obj.name, obj.shape, np.array(obj.position), obj.radius, obj.length)
        log.info("placed %s r=%.1f mm at %s", obj.shape, obj.radius * 1e3, np.round(obj.position, 4).tolist())


def fill_state(state: HandState, sim: SimulatedHand) -> tuple[np.ndarray, np.ndarray]:
    state.positions.extend(sim.joint_positions().tolist())
    positions, quats = sim.tip_poses()
    touching: dict[str, list[str]] = {f: [] for f in sim.hand.fingers}
    force: dict[str, float] = dict.fromkeys(sim.hand.fingers, 0.0)
    for a, b in sim.touching_fingers():
        touching[a].append(b)
        touching[b].append(a)
    for contact in sim.contacts():
        name = sim.object_names.get(contact.body, "object")
        if name not in touching[contact.finger]:
            touching[contact.finger].append(name)
        force[contact.finger] += contact.normal_force
    for i, finger in enumerate(sim.hand.fingers):
        fs = state.fingers.add(finger=finger, touching=touching[finger], normal_force_n=force[finger])
        fs.tip_position.x, fs.tip_position.y, fs.tip_position.z = (float(v) for v in positions[i])
        o = fs.tip_orientation
        o.x, o.y, o.z, o.w = (float(v) for v in quats[i])
    return positions, quats


def frame_transforms(hand: str, fingers: tuple[str, ...], positions, quats, stamp_ns: int) -> bytes:
    """Fingertip poses as foxglove.FrameTransforms (parent: the hand frame), for viewers."""
    msg = FrameTransforms()
    for i, finger in enumerate(fingers):
        tf = msg.transforms.add(parent_frame_id=hand, child_frame_id=f"{hand}/{finger}_tip")
        tf.timestamp.FromNanoseconds(stamp_ns)
        tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in positions[i])
        r = tf.rotation
        r.x, r.y, r.z, r.w = (float(v) for v in quats[i])
    return msg.SerializeToString()


def serve(ctx: ServiceContext, args: argparse.Namespace) -> None:
    hand = load_hand(args.hand)
    settings = SimulationSettings(
        timestep=1.0 / args.physics_rate,
        position_gain=args.position_gain,
        velocity_gain=args.velocity_gain,
        gui=args.gui,
    )
    sim = SimulatedHand(hand, settings)
    place_object(sim, args.scenario, ctx.log)
    inbox = CommandInbox(ctx, hand)
    scenario = {"pending": None}

    def on_control(sample) -> None:
        try:
            msg = decode(sample.payload.to_bytes(), Control)
        except MessageError as exc:
            ctx.rejections.reject(exc, "control")
            return
        if msg.action == Control.START and msg.scenario:
            scenario["pending"] = msg.scenario

    state_out = Outlet(ctx.session, ctx.keys.state(hand.name), ctx.name, latest_value=False)
    tf_out = Outlet(ctx.session, ctx.keys.tf(hand.name), ctx.name, latest_value=False)
    ctx.session.declare_subscriber(ctx.keys.command(hand.name), inbox)
    ctx.session.declare_subscriber(ctx.keys.control, on_control)
    ctx.ready()
    every = max(1, round(args.physics_rate / args.state_rate))
    ticker = Ticker(args.physics_rate)
    lock = None if args.phase_lead_us < 0 else PhaseLock(round(args.phase_lead_us * 1e3), ticker.period_ns // 20)
    steps = 0
    receipts: list[CommandReceipt] = []
    stale_ns = round(args.stale_after * 1e6)
    was_stale = False
    try:
        while ticker.wait(ctx.stop):
            if scenario["pending"]:
                place_object(sim, scenario["pending"], ctx.log)
                scenario["pending"] = None
            q, new = inbox.take()
            if q is not None:
                sim.command(q)
            receipts.extend(new)
            sim.step()
            steps += 1
            if steps % every == 0:
                arrivals = inbox.take_arrivals()
                if lock is not None:
                    ticker.shift(lock.correction_ns(ticker, arrivals))
                stale = inbox.stale(time.time_ns(), stale_ns)
                if stale != was_stale:
                    was_stale = stale
                    if stale:
                        ctx.log.warning("commands went stale: holding the last one")
                    else:
                        ctx.log.info("commands back: following them")
                state = HandState(
                    hand=hand.name, physics_steps=steps, sim_time_s=steps * settings.timestep, command_stale=stale
                )
                state.receipts.extend(receipts)
                receipts.clear()
                positions, quats = fill_state(state, sim)
                state_out.put(state)
                tf_out.put_raw(frame_transforms(hand.name, hand.fingers, positions, quats, state.header.stamp_ns))
    finally:
        sim.close()  # the subscribers go with the session's close, which run_service bounds in time
    if lock is None:
        phase = "off"
    elif lock.arrival_lead_ns is None:
        phase = "no steady command phase"
    else:
        phase = f"commands arrived {lock.arrival_lead_ns / 1e3:.0f} µs before a tick"
    ctx.log.info(
        "%d physics steps, %d late ticks; phase lock: %s; rejected %s",
        steps,
        ticker.late,
        phase,
        dict(ctx.rejections.counts) or "none",
    )
