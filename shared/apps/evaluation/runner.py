"""Lock-step runs of one experiment on one target hand with one mapping.

Each PH frame is mapped, the command applied to the simulator and the physics stepped, and the simulator's contacts
fed back to the PH motion, before the next frame is produced: the services' own nodes (source, mapper, simulator)
driven in lock-step on a simulated clock, so a run is a deterministic function of its inputs, goes as fast as the
CPU allows, and applies the services' grasp-feedback rule.

The simulator is the services' (the same class and gains), and motion time and physics time agree: the frame rate
sets how many physics steps separate two commands.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from shared.algorithms.mapping import Mapper, resolve_parameters
from shared.algorithms.simulation.scenarios import GraspObject, grasp_object, rod_for
from shared.core.errors import HandmapError, ParameterError
from shared.models.hands import HandKinematics, load_hand
from shared.models.human.motions import APPROACH, HOLD, OPPOSING, RELEASE, Motion, closing, rod_pinch, tip_to_tip
from shared.nodes.base import Node
from shared.nodes.figures.contacts import object_touches
from shared.nodes.lockstep import LockStep
from shared.nodes.mapper import MapperConfig, MapperNode
from shared.nodes.sim import SimConfig, SimNode
from shared.nodes.source import SourceConfig, SourceNode
from shared.wire.transport.keys import PH_JOINTS, th

EXPERIMENTS = ("tip_to_tip", "sphere", "cylinder")
HYBRIDS = ("distance", "workspace")
# [s] a finger touches the object "at the last frame" if it touched it this long before it at most: a fingertip a
# stiff position motor presses on the rod bounces off it for a frame or a few (dlr_hit2's thumb: 5-20 ms, the
# command unchanged), and the grasp is not lost for that.
CONTACT_BOUNCE_S = 0.02
# The TH fingers that must touch the object at the last frame for the grasp to count (None: every TH finger).
GRASP_FINGERS: dict[str, tuple[str, ...] | None] = {"sphere": None, "cylinder": ("thumb", "index")}


@dataclass(frozen=True)
class RunSettings:
    """How finely the experiments are run.

    frame_rate [Hz]: PH frames per second of motion time (the services' source runs 500 Hz; the evaluation is
        coarser to fit its time budget: at 200 Hz the tip-to-tip metrics are within ~2 % of 500 Hz, at 100 Hz up
        to ~15 % off, the IK having half the iterations per second of motion to follow the transitions).
    physics_rate [Hz]: simulator steps per second of motion time. The sim service steps at 1 kHz; 400 Hz (2.5 ms,
        finer than PyBullet's default 4.2 ms) keeps the evaluation within its time budget, the physics being ~40 %
        of its CPU. It changes when fingers touch the objects by ~10 ms and the simulated grasp poses (`value_sim`)
        a little; the metrics from the command, barely (`handmap eval --physics-rate 1000` to compare).
    settle [s]: after the sphere's closing motion ends, the PH holds its last pose this long before the grasp is
        measured, so that the simulated fingers come to rest.
    simulate: run the simulator; off only where it cannot change the result (tip-to-tip has no object, so no
        feedback: the sensitivity sweep maps without it).
    """

    frame_rate: float = 200.0
    physics_rate: float = 400.0
    settle: float = 0.5
    primary: str = "paradigmatic"
    simulate: bool = True

    def __post_init__(self) -> None:
        if not 1.0 <= self.frame_rate <= self.physics_rate:
            raise ParameterError(f"frame_rate must be within [1, physics_rate], got {self.frame_rate}")
        steps = self.physics_rate / self.frame_rate
        if abs(steps - round(steps)) > 1e-9:
            raise ParameterError(
                f"physics_rate / frame_rate must be an integer (physics steps per frame), got {steps:g}"
            )

    @property
    def steps_per_frame(self) -> int:
        return round(self.physics_rate / self.frame_rate)


@dataclass(frozen=True)
class Plan:
    """What an experiment plays: the PH motion, for how long, which TH fingers stop on contact, which object."""

    experiment: str
    motion: Motion
    duration: float  # [s]
    stopping: tuple[str, ...]  # TH fingers
    obj: GraspObject | None
    snapshots: dict[str, float]  # label -> time [s] of a moment to draw (contact, grasp)
    enforce: str | None = None  # the mapping the experiment enforces instead of the run's own (None: its own)


def plan(experiment: str, mapper: Mapper, settings: RunSettings) -> Plan:
    """The protocol of Meattini et al. (2022), Section 3, as a motion, a duration, a stopping rule and an object."""
    primary, target = mapper.primary, mapper.target
    if experiment == "tip_to_tip":
        # The whole PH motion on every TH (the same PH input for all); TH fingers follow their PH source fingers.
        motion = tip_to_tip(primary)
        period = APPROACH + HOLD + RELEASE
        snapshots = {}
        for f in target.fingers:
            source = target.config.finger(f).source
            if f != "thumb" and source in OPPOSING:
                snapshots[f"thumb–{f} contact"] = OPPOSING.index(source) * period + APPROACH + HOLD / 2
        return Plan(experiment, motion, motion.duration, (), None, snapshots)
    if experiment == "sphere":
        # Only the joint mapping is enforced (the paper's protocol, "so both mappings coincide"): the hybrids run
        # with k ≡ 0, which no PH motion could give the distance-based one (its thumb gain is 1 throughout,
        # eq. 17). The Cartesian baseline keeps k ≡ 1 (reported as it comes).
        motion = closing(primary)
        duration = motion.duration + settings.settle
        obj = grasp_object("sphere", target.name, primary.name)
        enforce = "joint" if mapper.params.mode in HYBRIDS else None
        return Plan(experiment, motion, duration, target.fingers, obj, {"sphere grasp": duration}, enforce)
    if experiment == "cylinder":
        # The rod pinch (motions.rod_pinch) in to contact and held (its release is not part of the grasp).
        motion = rod_pinch(primary)
        obj = rod_for(mapper, settings.frame_rate)
        return Plan(experiment, motion, APPROACH + HOLD, ("thumb", "index"), obj, {"cylinder grasp": APPROACH + HOLD})
    raise ParameterError(f"unknown experiment {experiment!r}: known experiments are {', '.join(EXPERIMENTS)}")


@dataclass
class Trace:
    """Everything one run produced, frame by frame (N frames); rows of k follow `fingers` (the TH's)."""

    hand: str
    mapping: str
    experiment: str
    fingers: tuple[str, ...]
    parameters: dict[str, Any]
    t: np.ndarray  # (N,) motion time [s]
    q_primary: np.ndarray  # (N, nq_PH) the PH frame as mapped (held fingers applied) [rad]
    q_command: np.ndarray  # (N, nq_TH) the mapper's command [rad]
    q_sim: np.ndarray | None  # (N, nq_TH) simulated joint positions after the frame's physics steps [rad]
    k: np.ndarray  # (N, F) the mapping's own gains (joint: 0, cartesian: 1)
    k_reference: np.ndarray  # (N, F) the distance-based gains of the same PH frame (the baselines' windows)
    converged: np.ndarray  # (N,) bool, the IK's flag
    compute_us: np.ndarray  # (N,) mapper compute per frame [µs]
    contact_time: dict[str, float] = field(default_factory=dict)  # TH finger -> first time touching the object [s]
    held: tuple[str, ...] = ()  # TH fingers whose PH finger was stopped by a contact
    final_contacts: tuple[str, ...] = ()  # TH fingers touching the object at the last frame (CONTACT_BOUNCE_S)
    obj: GraspObject | None = None
    snapshots: dict[str, int] = field(default_factory=dict)  # label -> frame index
    enforced: str | None = None  # the mapping the experiment ran instead of `mapping` (sphere hybrids: joint)
    grasp_fingers: tuple[str, ...] = ()  # TH fingers that must touch at the last frame (no object: none)
    contact_gain: dict[str, float] = field(default_factory=dict)  # TH finger -> the index's k at its first touch

    @property
    def grasped(self) -> bool | None:
        """Every finger of `grasp_fingers` touches the object at the last frame (None: no object)."""
        if self.obj is None:
            return None
        return all(f in self.final_contacts for f in self.grasp_fingers)


def make_mapper(
    primary: HandKinematics, target: HandKinematics, mapping: str, overrides: Mapping[str, Any] | None = None
) -> Mapper:
    params = resolve_parameters(target.config.mapping, {**(overrides or {}), "mode": mapping})
    return Mapper(primary, target, params)


def run(
    mapper: Mapper,
    reference: Mapper,
    experiment: str,
    settings: RunSettings,
) -> Trace:
    """Run one experiment in lock-step on the services' nodes (`shared.nodes.lockstep`). `reference`: a
    distance-mode mapper of the same hands (for its gains only)."""
    primary, target = mapper.primary, mapper.target
    p = plan(experiment, mapper, settings)
    own_mode, parameters = mapper.params.mode, mapper.params.as_dict()
    if p.enforce is not None and p.enforce != mapper.params.mode:
        mapper = Mapper(primary, target, mapper.params.replace(mode=p.enforce))
    n = round(p.duration * settings.frame_rate) + 1
    times = np.arange(n) / settings.frame_rate
    q_ph = np.empty((n, primary.nq))
    q_cmd = np.empty((n, target.nq))
    q_sim = np.empty((n, target.nq)) if settings.simulate else None
    n_f = len(target.fingers)
    k, k_ref = np.empty((n, n_f)), np.empty((n, n_f))
    converged, compute = np.empty(n, dtype=bool), np.empty(n)
    source = SourceNode(
        SourceConfig(hand=primary.name, scenario=experiment, rate_hz=settings.frame_rate, once=True),
        motion=p.motion,
    )
    mapper_node = MapperNode(MapperConfig(hand=target.name, primary=primary.name), mapper=mapper)
    sim = None
    if settings.simulate:
        sim = SimNode(
            SimConfig(
                hand=str(target.config.folder),  # (a hand given by path has a name no registry knows)
                physics_rate_hz=settings.physics_rate,
                state_rate_hz=settings.frame_rate,
                phase_lead_ns=None,
                start_at_first_command=True,
                command_rate_hz=settings.frame_rate,  # a frame's physics steps in one tick, a state each
            )
        )
        sim.place(p.obj)
    nodes: dict[str, Node] = {"source": source, "mapper": mapper_node}
    if sim is not None:
        nodes["sim"] = sim
    graph = LockStep(nodes, settings.frame_rate)
    streams = {kind: th(target.name, kind) for kind in ("command", "mapping", "state")}
    contact_time: dict[str, float] = {}
    contact_gain: dict[str, float] = {}
    index = "index" if "index" in target.fingers else target.fingers[1]
    last_touch: dict[str, float] = {}  # TH finger -> the last time [s] it touched the object
    try:
        for i, t in enumerate(times):
            out = graph.step()
            frames, commands, infos = out[PH_JOINTS], out[streams["command"]], out[streams["mapping"]]
            if len(frames) != 1 or len(commands) != 1 or len(infos) != 1:
                raise HandmapError(f"{target.name} {experiment}: frame {i} was not mapped")
            frame, command, info = frames[0], commands[0], infos[0]
            q_ph[i], q_cmd[i] = frame.positions, command.positions
            k[i] = [f.k for f in info.fingers]
            k_ref[i] = reference.gains(reference.ph_tips.poses(q_ph[i])[0])
            converged[i], compute[i] = info.converged, info.compute_ns / 1e3
            if out[streams["state"]]:
                assert q_sim is not None  # (states come from the simulator)
                state = out[streams["state"]][-1]
                q_sim[i] = state.positions
                if p.obj is not None:
                    for finger in object_touches(state, target.config):
                        last_touch[finger] = float(t)
                        if finger not in contact_time:
                            contact_time[finger] = float(t)
                            contact_gain[finger] = float(k[i, target.fingers.index(index)])
    finally:
        if sim is not None:
            sim.close()
    snapshots = {label: int(np.argmin(np.abs(times - at))) for label, at in p.snapshots.items()}
    stopped = source.hold.held if source.hold is not None else {}
    held = {f for f in p.stopping if f in contact_time and target.config.finger(f).source in stopped}
    required = GRASP_FINGERS.get(experiment) or target.fingers
    return Trace(
        hand=target.name,
        mapping=own_mode,
        experiment=experiment,
        fingers=target.fingers,
        parameters=parameters,
        t=times,
        q_primary=q_ph,
        q_command=q_cmd,
        q_sim=q_sim,
        k=k,
        k_reference=k_ref,
        converged=converged,
        compute_us=compute,
        contact_time=contact_time,
        held=tuple(f for f in target.fingers if f in held),
        final_contacts=tuple(f for f in target.fingers if last_touch.get(f, -math.inf) >= times[-1] - CONTACT_BOUNCE_S),
        obj=p.obj,
        snapshots=snapshots,
        enforced=p.enforce if p.enforce != own_mode else None,
        grasp_fingers=tuple(required) if p.obj is not None else (),
        contact_gain=contact_gain,
    )


def run_named(
    hand: str,
    mapping: str,
    experiment: str,
    settings: RunSettings | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> Trace:
    """`run` by names: loads the hands and builds the mappers (workspace data from the cache, or built)."""
    settings = settings or RunSettings()
    primary, target = load_hand(settings.primary), load_hand(hand)
    return run(
        make_mapper(primary, target, mapping, overrides),
        make_mapper(primary, target, "distance"),
        experiment,
        settings,
    )
