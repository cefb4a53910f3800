"""The graph's nodes in lock-step on a simulated clock: each PH frame mapped, the command simulated, and the
simulator's state fed back to the source before the next frame — deterministic, as fast as the CPU allows.

The messages pass between the nodes as they would over the transport (stamped with sequence numbers and the
simulated time), so a lock-step run exercises the code the services run.
"""

from __future__ import annotations

from typing import NamedTuple

from shared.nodes.mapper import MapperNode
from shared.nodes.sim import SimNode
from shared.nodes.source import SourceNode
from shared.wire.messages import HandJoints, HandState, JointCommand, MappingInfo, Stamper


class Step(NamedTuple):
    """One frame's messages; `command` and `info` are None when the mapper rejected the frame, `state` when no
    simulator runs."""

    frame: HandJoints
    command: JointCommand | None
    info: MappingInfo | None
    state: HandState | None


class LockStep:
    """source → mapper → simulator → source, one frame per `step()`.

    The simulated clock starts at 0 and advances one frame period a step; the simulator ticks `physics_rate /
    frame_rate` times a frame and reports its state once, after the last of them (its `state_rate_hz` must be
    the frame rate)."""

    def __init__(self, source: SourceNode, mapper: MapperNode, sim: SimNode | None = None):
        self.source, self.mapper, self.sim = source, mapper, sim
        self.frame_rate = source.config.rate_hz
        self.frames = 0
        self._stampers = {name: Stamper(name) for name in ("source", "mapper")}
        if sim is not None:
            steps = sim.config.physics_rate_hz / self.frame_rate
            if abs(steps - round(steps)) > 1e-9 or sim.every != round(steps):
                raise ValueError("the simulator must step a whole number of times a frame and report once a frame")
            self.steps_per_frame = round(steps)

    def step(self) -> Step | None:
        """The next frame through the graph (None while the source is paused)."""
        now_ns = round(self.frames / self.frame_rate * 1e9)
        self.frames += 1
        frame = self.source.tick()
        if frame is None:
            return None
        self._stampers["source"].stamp(frame, now_ns)
        command = self.mapper.on_frame(frame, now_ns)
        if command is None:
            return Step(frame, None, None, None)
        self._stampers["mapper"].stamp(command, now_ns)
        info = self.mapper.mapping_info()
        state = None
        if self.sim is not None:
            self.sim.on_command(command, now_ns)
            period_ns = self.sim.schedule.period_ns
            for i in range(self.steps_per_frame):
                output = self.sim.tick(now_ns + i * period_ns)
            assert output is not None  # the last tick of a frame reports (checked in __init__)
            state = output.state
            self.source.on_state(state)
        return Step(frame, command, info, state)
