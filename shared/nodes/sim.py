"""The simulator's logic: commands checked and the newest one applied at each physics tick, the ticks
phase-locked to the commands' arrival, and the hand's state (joints, fingertips, contacts, a receipt per command)
reported at its own rate."""

from __future__ import annotations

import logging
import threading
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from shared.algorithms.simulation import SimulatedHand, SimulationSettings
from shared.algorithms.simulation.scenarios import GraspObject, grasp_object
from shared.core.errors import MessageError, ParameterError
from shared.core.pacing import PhaseLock, Schedule, StampRate
from shared.core.sides import per_side
from shared.models.hands import HandKinematics, load_hand
from shared.nodes.base import Envelope, Rejections
from shared.wire.messages import CommandReceipt, Control, HandState, JointCommand
from shared.wire.messages.checks import CommandCheck
from shared.wire.messages.transforms import TF_RATE_HZ, HandTransforms
from shared.wire.transport.keys import CONTROL, th


@dataclass(frozen=True)
class SimConfig:
    """physics_rate_hz [Hz]: physics steps a second; state_rate_hz [Hz]: state messages a second; phase_lead_ns
    [ns]: tick this long after the commands' usual arrival (None: the ticks keep their phase); stale_after_ns
    [ns]: no command for this long reports the commands stale; start_at_first_command: the hand starts at rest in
    the first command's pose rather than moving there (the evaluation's runs start without a transient); mode: the
    mapping that drives the hand (None: the hand's own), which decides where the cylinder scenario's rod goes
    (`scenarios.rod_for`); command_rate_hz [Hz]: how often the hand's commands come, when known (None: every
    physics step may bring one), which sets `steps_per_tick`; side: the PH side the hand follows, whose scenario
    (`scenario` may name one per side: `right=sphere,left=cylinder`) places the object."""

    hand: str
    physics_rate_hz: float = 1000.0
    state_rate_hz: float = 100.0
    scenario: str = "tip_to_tip"
    position_gain: float = 0.3
    velocity_gain: float = 1.0
    gui: bool = False
    phase_lead_ns: int | None = 150_000
    stale_after_ns: int = 50_000_000
    start_at_first_command: bool = False
    link_poses: bool = False  # every link's pose in outputs, for the service's TF tree (the evaluation reads none)
    link_poses_rate_hz: float = TF_RATE_HZ  # [Hz] at most this often (by the ticks' clock): a viewer's rate
    mode: str | None = None
    command_rate_hz: float | None = None
    side: str = "right"

    @property
    def steps_per_tick(self) -> int:
        """Physics steps run back to back at each tick: a command period's worth (at most a state period's), as a
        command applies at the first tick after it arrives anyway. The same steps with the same commands, fewer
        wake-ups: each costs ~15-25 µs of CPU and the GIL's hand-over, besides the step (~60-120 µs)."""
        if not self.command_rate_hz:
            return 1
        per_command = int(self.physics_rate_hz / self.command_rate_hz + 1e-9)
        return max(1, min(per_command, round(self.physics_rate_hz / self.state_rate_hz)))

    @property
    def tick_rate_hz(self) -> float:
        return self.physics_rate_hz / self.steps_per_tick


class SimOutput(NamedTuple):
    state: HandState
    tip_positions: np.ndarray  # (F, 3) [m] in the hand frame, as in `state` (for the viewers' transforms)
    tip_quaternions: np.ndarray  # (F, 4) x, y, z, w
    link_positions: np.ndarray | None = None  # (L, 3) [m] every link frame, hand frame (SimConfig.link_poses), if due
    link_quaternions: np.ndarray | None = None  # (L, 4) x, y, z, w


class CommandInbox:
    """The command stream's receiving side: checks each command, keeps the newest and a receipt of each.

    Commands arrive on the transport's threads while the ticks run on another, hence the lock."""

    def __init__(self, hand: HandKinematics, rejections: Rejections, log: logging.Logger):
        self.hand, self.rejections, self.log = hand, rejections, log
        self.lock = threading.Lock()
        self.newest: np.ndarray | None = None
        self.receipts: list[CommandReceipt] = []
        self.arrivals: list[int] = []  # receive times of the fresh commands since the last take [ns]
        self.check = CommandCheck(hand)
        self.last_received_ns = 0
        self.upstream_stale = False  # the newest command is the mapper's held one (its own input went stale)
        self.other_publishers = 0  # publishers of commands that appeared beside the first

    def receive(self, command: JointCommand, now_ns: int) -> bool:
        """Check and keep `command`, received at `now_ns`; False if rejected."""
        try:
            q = self._check(command)
        except MessageError as exc:
            self.rejections.reject(exc, "command")
            return False
        with self.lock:
            self.newest = q
            self.last_received_ns = now_ns
            self.upstream_stale = command.stale
            if command.stale:  # a held command maps no new frame: no receipt, no latency figure
                return True
            receipt = CommandReceipt(
                command_seq=command.header.seq, command_stamp_ns=command.header.stamp_ns, received_ns=now_ns
            )
            receipt.lineage.CopyFrom(command.lineage)
            self.receipts.append(receipt)
            self.arrivals.append(now_ns)
        return True

    def _check(self, command: JointCommand) -> np.ndarray:
        q = np.array(self.check.check(command))
        other = self.check.another_publisher
        if other:
            self.other_publishers += 1
            self.log.error(
                "commands from %r beside %s: two mappers drive this hand (another graph on this session?)",
                other,
                ", ".join(repr(p) for p in self.check.sequence.last if p != other),
            )
        return q

    def stale(self, now_ns: int, limit_ns: int) -> bool:
        """Whether the commands went stale: none for `limit_ns`, or the newest one is the mapper's held command."""
        with self.lock:
            return self.last_received_ns > 0 and (self.upstream_stale or now_ns - self.last_received_ns > limit_ns)

    def take(self) -> tuple[np.ndarray | None, list[CommandReceipt], list[int]]:
        """The newest command not yet applied (or None), the receipts and the arrival times since the last take."""
        with self.lock:
            q, self.newest = self.newest, None
            receipts, self.receipts = self.receipts, []
            arrivals, self.arrivals = self.arrivals, []
        return q, receipts, arrivals


class SimNode:
    """`step(inputs, now_ns)` at `schedule`'s due times (`tick_rate_hz`, `steps_per_tick` physics steps each):
    commands (`th/<hand>/command`) and controls in, the state (`th/<hand>/state`) out once a state period's steps
    are done, and with it the link transforms (`th/<hand>/tf`, serialized) when a tree is due. Commands may also
    come through `on_command(command, now_ns)`, from any thread, as they arrive; `tick(now_ns)` is the step's
    physics and state.

    `now_ns` is the node's clock [ns], the one the commands' stamps are on (wall-clock time in a service); the
    schedule runs on it too, so that the phase lock compares like with like. Not thread-safe beyond the inbox:
    ticks, controls and `close` come from one thread."""

    def __init__(
        self,
        config: SimConfig,
        rejections: Rejections | None = None,
        log: logging.Logger | None = None,
        schedule: Schedule | None = None,
    ):
        """`schedule`: the ticks' schedule, shared with whoever sleeps until they are due (None: one of the node's
        own starting at 0, for a caller that ticks on a simulated clock)."""
        self.config = config
        self.log = log or logging.getLogger("handmap.sim")
        self.rejections = rejections or Rejections(self.log)
        self.hand = load_hand(config.hand)
        self.settings = SimulationSettings(
            timestep=1.0 / config.physics_rate_hz,
            position_gain=config.position_gain,
            velocity_gain=config.velocity_gain,
            gui=config.gui,
        )
        self.schedule = schedule or Schedule(config.tick_rate_hz)
        self.sim = SimulatedHand(self.hand, self.settings)
        self.inbox = CommandInbox(self.hand, self.rejections, self.log)
        self.every = max(1, round(config.physics_rate_hz / config.state_rate_hz))  # physics steps a state
        self.steps_per_tick = config.steps_per_tick
        self.link_poses_due = StampRate(config.link_poses_rate_hz).due if config.link_poses else None
        lead = config.phase_lead_ns
        self.phase_lock = None if lead is None else PhaseLock(lead, self.schedule.period_ns // 20)
        self.steps = 0
        self.was_stale = False
        self.session_stopped = False  # a STOP came: commands that stop are the session's end, not a fault
        self._receipts: list[CommandReceipt] = []
        self._arrivals: list[int] = []
        self._started = not config.start_at_first_command
        self._pending_scenario: str | None = None
        self.place(self._object(config.scenario))
        self.subscribes = (th(self.hand.name, "command"), CONTROL)
        self._state_stream, self._tf_stream = th(self.hand.name, "state"), th(self.hand.name, "tf")
        self.transforms = HandTransforms.of(self.sim) if config.link_poses else None

    def step(self, inputs: Sequence[Envelope], now_ns: int) -> Iterator[Envelope]:
        """One tick: what came in applied, the physics stepped; the state, then (if due) the link transforms,
        stamped like the state (its publisher stamps it when it is yielded)."""
        for envelope in inputs:
            if envelope.stream == CONTROL:
                self.on_control(envelope.message)
            elif envelope.stream == self.subscribes[0]:
                self.on_command(envelope.message, now_ns)
        output = self.tick(now_ns)
        if output is None:
            return
        yield Envelope(self._state_stream, output.state)
        o = output
        if self.transforms is not None and o.link_positions is not None and o.link_quaternions is not None:
            stamp_ns = o.state.header.stamp_ns or now_ns
            tree = self.transforms.build(
                o.tip_positions, o.tip_quaternions, o.link_positions, o.link_quaternions, stamp_ns
            )
            yield Envelope(self._tf_stream, tree)

    def on_command(self, command: JointCommand, now_ns: int) -> bool:
        return self.inbox.receive(command, now_ns)

    def on_control(self, msg: Control) -> None:
        """A START of another scenario swaps the object at the next tick."""
        if msg.action == Control.START and msg.scenario:
            self._pending_scenario = msg.scenario
        if msg.action in (Control.STOP, Control.START):
            self.session_stopped = msg.action == Control.STOP

    def _object(self, scenario: str) -> GraspObject | None:
        """The object of this hand's side's scenario (`per_side`: one scenario for both sides, or each side's)."""
        try:
            name = per_side(scenario, "scenario", "tip_to_tip")[self.config.side]
        except ParameterError as exc:
            self.rejections.reject(MessageError("unknown_scenario", str(exc)), "control")
            return None
        return grasp_object(name, self.hand.name, mode=self.config.mode)

    def place(self, obj: GraspObject | None) -> None:
        """The scenario's object in front of the hand (None: nothing), replacing any placed before."""
        self.sim.remove_objects()
        if obj is not None:
            self.sim.add_object(obj.name, obj.shape, np.array(obj.position), obj.radius, obj.length)
            self.log.info("placed %s r=%.1f mm at %s", obj.shape, obj.radius * 1e3, np.round(obj.position, 4).tolist())

    def tick(self, now_ns: int) -> SimOutput | None:
        if self._pending_scenario:
            self.place(self._object(self._pending_scenario))
            self._pending_scenario = None
        q, receipts, arrivals = self.inbox.take()
        if q is not None:
            if self._started:
                self.sim.command(q)
            else:
                self.sim.reset(q)
                self._started = True
        self._receipts.extend(receipts)
        self._arrivals.extend(arrivals)
        self.sim.step(self.steps_per_tick)
        before, self.steps = self.steps, self.steps + self.steps_per_tick
        if self.steps // self.every == before // self.every:  # no state due in this tick's steps
            return None
        if self.phase_lock is not None:
            self.schedule.shift(self.phase_lock.correction_ns(self.schedule, self._arrivals))
        self._arrivals.clear()
        stale = self.inbox.stale(now_ns, self.config.stale_after_ns)
        if stale != self.was_stale:
            self.was_stale = stale
            if stale and self.session_stopped:
                self.log.info("the session stopped: holding the last command")
            elif stale:
                self.log.warning("commands went stale: holding the last one")
            else:
                self.log.info("commands back: following them")
        state = HandState(
            hand=self.hand.name,
            physics_steps=self.steps,
            sim_time_s=self.steps * self.settings.timestep,
            command_stale=stale,
        )
        state.receipts.extend(self._receipts)
        self._receipts.clear()
        positions, quats = self._fill(state)
        if self.link_poses_due is not None and self.link_poses_due(now_ns):
            return SimOutput(state, positions, quats, *self.sim.link_poses())
        return SimOutput(state, positions, quats)

    def _fill(self, state: HandState) -> tuple[np.ndarray, np.ndarray]:
        sim = self.sim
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
        for own in sim.self_contacts():
            sc = state.self_contacts.add(link_a=own.link_a, link_b=own.link_b, depth_m=own.depth)
            sc.position.x, sc.position.y, sc.position.z = (float(v) for v in own.position)
        return positions, quats

    def phase_report(self) -> str:
        if self.phase_lock is None:
            return "off"
        if self.phase_lock.arrival_lead_ns is None:
            return "no steady command phase"
        return f"commands arrived {self.phase_lock.arrival_lead_ns / 1e3:.0f} µs before a tick"

    def close(self) -> None:
        self.sim.close()
