"""What the ros2 service takes in from ROS 2: `sensor_msgs/JointState` messages, checked, as handmap messages.

- A robot's measured joints (`handmap run --hand H --robot ros2[:TOPIC]`): `RobotStateNode` turns each into the
  simulator's message, `th/H/state` (`HandState`): positions in canonical order (through the hand's `[ros2]` name
  table), tips by forward kinematics of the measured joints, and the receipts of the commands the service sent the
  robot since the previous state, so that the metrics logger joins them as it does a simulator's. A robot that
  stops publishing is flagged: its last state again, `state_stale`, until it is back.
- A glove or tracker publishing the PH's 20 joint angles (`--input ros2:TOPIC`): `PhJointsInput` turns each into
  the session's input, `ph/joints` (`HandJoints`), which the mapper then checks like any frame.

No rclpy here: the service turns each ROS message into a `JointStateIn` record first, so this runs and is tested
in process without ROS. What fails a check (names the hand does not have, or lacking one of its joints, names and
positions of different lengths, a value not finite, a stamp not after the previous one) is rejected by reason and
never forwarded.
"""

from __future__ import annotations

import logging
import math
import threading
from dataclasses import dataclass

import numpy as np

from shared.core.errors import MessageError, ParameterError
from shared.core.rotations import quat_from_matrix
from shared.models.hands import HandKinematics, load_hand
from shared.nodes.base import Rejections
from shared.wire.messages import CommandReceipt, HandJoints, HandState, JointCommand

DEFAULT_STATE_TOPIC = "/joint_states"  # what ROS 2 drivers (joint_state_broadcaster) publish


@dataclass(frozen=True)
class JointStateIn:
    """A received `sensor_msgs/JointState`: `header.stamp` [ns], names and positions [rad] as the message has them
    (velocities and efforts are not used)."""

    stamp_ns: int
    names: tuple[str, ...]
    positions: tuple[float, ...]


class JointStateCheck:
    """A JointState of one hand, checked and put in the hand's canonical order: its names are the hand's `[ros2]`
    names (hand.toml), in any order, each once and all of them; one finite position each; stamps increasing."""

    def __init__(self, hand: HandKinematics):
        self.hand = hand
        ros2 = hand.config.ros2
        self.index = dict(zip(ros2.names, ros2.order))  # ROS name -> canonical index
        self.last_stamp_ns = 0

    def check(self, msg: JointStateIn) -> np.ndarray:
        """(nq,) [rad] in canonical order, or MessageError."""
        names, positions = msg.names, msg.positions
        if len(names) != len(positions):
            raise MessageError("joint_count", f"{len(names)} joint names and {len(positions)} positions")
        unknown = [n for n in names if n not in self.index]
        if unknown:
            raise MessageError(
                "joint_names", f"joints {unknown} are not {self.hand.name}'s; its ROS names are {list(self.index)}"
            )
        if len(set(names)) != len(names):
            raise MessageError("joint_names", f"a joint named twice in {list(names)}")
        if len(names) != len(self.index):
            missing = [n for n in self.index if n not in set(names)]
            raise MessageError("joint_count", f"joints {missing} of {self.hand.name} are missing")
        for name, value in zip(names, positions):
            if not math.isfinite(value):
                raise MessageError("nonfinite", f"{name} = {value}")
        if msg.stamp_ns <= 0:
            raise MessageError("timestamp", "a JointState without a stamp (header.stamp is 0)")
        if msg.stamp_ns <= self.last_stamp_ns:
            raise MessageError(
                "timestamp",
                f"stamp {msg.stamp_ns} ns is not after the previous one ({self.last_stamp_ns} ns): "
                f"{(self.last_stamp_ns - msg.stamp_ns) / 1e6:.3f} ms back",
            )
        self.last_stamp_ns = msg.stamp_ns
        q = np.empty(len(names))
        for name, value in zip(names, positions):
            q[self.index[name]] = value
        return q


class RobotStateNode:
    """One robot hand's measured state, as the simulator's `HandState`. Thread-safe: states (the ROS executor's
    thread), commands (Zenoh's) and ticks (the service's watchdog) arrive on threads of their own."""

    def __init__(
        self,
        hand: str,
        stale_after_ns: int,
        topic: str = DEFAULT_STATE_TOPIC,
        rejections: Rejections | None = None,
        log: logging.Logger | None = None,
    ):
        """`stale_after_ns` [ns]: no state for this long flags the robot stale."""
        if stale_after_ns <= 0:
            raise ParameterError(f"stale timeout for {hand}'s robot state: {stale_after_ns} ns, expected > 0")
        self.kin = load_hand(hand)
        if self.kin.config.role != "target":
            raise ParameterError(f"--robot for {hand}: not a target hand")
        self.topic = topic
        self.measured_by = f"ros2:{topic}"
        self.log = log or logging.getLogger("handmap.ros2")
        self.rejections = rejections or Rejections(self.log)
        self.check = JointStateCheck(self.kin)
        self.stale_after_ns = stale_after_ns
        self.lock = threading.Lock()
        self._receipts: list[CommandReceipt] = []
        self._last: HandState | None = None
        self._last_received_ns = 0
        self.stale = False
        self.states = 0  # measured states published
        self.stale_states = 0  # stale repeats published

    def on_command(self, command: JointCommand, received_ns: int) -> None:
        """A command the service sent to the robot (checked already): its receipt goes with the next state."""
        if command.stale:  # a mapper's held command maps no new frame: no receipt, as in the simulator
            return
        receipt = CommandReceipt(
            command_seq=command.header.seq, command_stamp_ns=command.header.stamp_ns, received_ns=received_ns
        )
        receipt.lineage.CopyFrom(command.lineage)
        with self.lock:
            self._receipts.append(receipt)

    def on_joint_state(self, msg: JointStateIn, now_ns: int) -> HandState | None:
        """The robot's state of one JointState received at `now_ns` [ns], or None (rejected)."""
        try:
            q = self.check.check(msg)
        except MessageError as exc:
            self.rejections.reject(exc, f"{self.kin.name} robot state")
            return None
        state = HandState(hand=self.kin.name, measured_by=self.measured_by, measured_stamp_ns=msg.stamp_ns)
        state.positions.extend(q.tolist())
        poses = self.kin.forward(q)
        quats = quat_from_matrix(poses.tip_rotation)
        for i, finger in enumerate(self.kin.fingers):
            fs = state.fingers.add(finger=finger)
            fs.tip_position.x, fs.tip_position.y, fs.tip_position.z = (float(v) for v in poses.tip_position[i])
            o = fs.tip_orientation
            o.x, o.y, o.z, o.w = (float(v) for v in quats[i])
        with self.lock:
            state.receipts.extend(self._receipts)
            self._receipts.clear()
            self._last, self._last_received_ns = state, now_ns
            if self.stale:
                self.stale = False
                self.log.info("%s's robot state is back on %s", self.kin.name, self.topic)
            self.states += 1
        return state

    def tick(self, now_ns: int) -> HandState | None:
        """At the service's watchdog period: once the robot's states stopped for the stale timeout, the last one
        again, flagged `state_stale` (None while they come, or before the first)."""
        with self.lock:
            if self._last is None or now_ns - self._last_received_ns <= self.stale_after_ns:
                return None
            if not self.stale:
                self.stale = True
                self.log.warning(
                    "%s's robot state is stale: nothing on %s for %.0f ms",
                    self.kin.name,
                    self.topic,
                    (now_ns - self._last_received_ns) / 1e6,
                )
            state = HandState()
            state.CopyFrom(self._last)
            del state.receipts[:]
            state.receipts.extend(self._receipts)
            self._receipts.clear()
            state.state_stale = True
            self.stale_states += 1
        return state


class PhJointsInput:
    """The PH's joints from a glove or tracker on ROS 2 (`--input ros2:TOPIC`), as the session's `ph/joints`
    frames: named as the primary hand's `[ros2]` table says (by default its URDF joint names), put in canonical
    order, stamped with the JointState's stamp as the frame's capture time (its lineage `source_stamp_ns`)."""

    def __init__(self, primary: str = "paradigmatic", rejections: Rejections | None = None):
        self.kin = load_hand(primary)
        if self.kin.config.role != "primary":
            raise ParameterError(f"--input ros2: {primary} is not a primary hand")
        self.rejections = rejections or Rejections(logging.getLogger("handmap.ros2"))
        self.check = JointStateCheck(self.kin)
        self.frames = 0

    def on_joint_state(self, msg: JointStateIn) -> HandJoints | None:
        try:
            q = self.check.check(msg)
        except MessageError as exc:
            self.rejections.reject(exc, "ph joint state")
            return None
        frame = HandJoints(hand=self.kin.name, joint_names=list(self.kin.joint_names), positions=q.tolist())
        self.frames += 1
        frame.lineage.source_seq, frame.lineage.source_stamp_ns = self.frames, msg.stamp_ns
        return frame
