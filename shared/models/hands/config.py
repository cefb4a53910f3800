"""`hand.toml`: what a URDF does not say about a hand — its fingers by name, its hand frame, its joint map, the
joints it holds still (a wrist) and fingertip points given in a link.

The format is documented in hands/README.md. Loading checks the config on its own; `kinematics` checks it against
the URDF (every joint and frame it names must exist there).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from shared.core.errors import HandConfigError, HandFileError
from shared.core.sides import SIDES

FINGER_NAMES = ("thumb", "index", "middle", "ring", "little")
ROLES = ("primary", "target")


@dataclass(frozen=True)
class HandFrame:
    """The hand frame in the URDF root link: its axes mean the same on every hand.

    x runs along the knuckle row from the little-finger side to the index side, y from the wrist towards the
    fingers, z = x × y is the palm normal pointing out of the palm (the way the fingers flex).
    """

    origin: np.ndarray  # (3,) [m] in the root link
    rotation: np.ndarray  # (3, 3) columns x, y, z of the hand frame in the root link


@dataclass(frozen=True)
class Finger:
    name: str  # thumb, index, middle, ring, little
    joints: tuple[str, ...]  # every revolute joint of the finger, base to tip, coupled ones included
    tip: str  # frame at the fingertip point
    base: str  # frame at the finger's base (its origin is used; the hand frame gives the axes)
    source: str  # target hands: the primary-hand finger this finger follows
    # The fingertip point as a placement in the `tip` link (hand.toml `tip_offset`, `tip_rpy`): None where the
    # tip link's own origin and axes are the fingertip frame (the built-in hands).
    tip_offset: tuple[float, float, float] | None = None  # [m] in the tip link's frame
    tip_rpy: tuple[float, float, float] | None = None  # [rad] roll, pitch, yaw as in a URDF <origin>

    @property
    def tip_frame(self) -> str:
        """The Pinocchio frame at the fingertip: the tip link, or an operational frame placed in it."""
        if self.tip_offset is None and self.tip_rpy is None:
            return self.tip
        return f"{self.name}_tip_point"


@dataclass(frozen=True)
class JointMapEntry:
    """Target joint = scale * primary joint + offset [rad], then clamped to the target joint's limits."""

    source: str  # primary-hand joint name
    scale: float = 1.0
    offset: float = 0.0  # [rad]


@dataclass(frozen=True)
class Ros2Joints:
    """How a ROS 2 driver names and orders a hand's actuated joints (hand.toml `[ros2]`): real drivers rename
    them (LEAP's are "0".."15") and a ros2_control forward controller takes its array in its own order.

    `names[i]` is the ROS name of the i-th joint of the ROS messages and `order[i]` its index in the hand's
    actuated joint vector (canonical order); with no `[ros2]` table, the URDF names in canonical order."""

    names: tuple[str, ...] = ()
    order: tuple[int, ...] = ()


@dataclass(frozen=True)
class HandConfig:
    name: str
    title: str
    role: str  # "primary" or "target"
    approximation: bool  # True where the kinematics are a stand-in, not the real hand's
    folder: Path
    urdf: Path
    frame: HandFrame
    fingers: tuple[Finger, ...]
    coupled: Mapping[str, tuple[str, float, float]]  # joint -> (driver, multiplier, offset), as in the URDF
    joint_map: Mapping[str, JointMapEntry]  # target joint -> entry; empty for the primary hand
    mapping: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))  # default mapping parameters
    held: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))  # joint -> fixed angle [rad]
    ros2: Ros2Joints = field(default_factory=Ros2Joints)  # the joints as a ROS 2 driver names and orders them
    # "left" or "right": which human hand this one is (or mirrors); its hand frame follows that side's convention
    # (hands/README.md, "The hand frame"), and a PH drives only target hands of its own side unless asked to mirror.
    side: str = "right"

    @property
    def actuated_joints(self) -> tuple[str, ...]:
        """The actuated joints in canonical order (fingers in hand.toml order, base to tip, coupled ones left out):
        the order of every joint vector a message carries."""
        return tuple(j for f in self.fingers for j in f.joints if j not in self.coupled)

    def finger(self, name: str) -> Finger:
        for f in self.fingers:
            if f.name == name:
                return f
        raise KeyError(name)

    @property
    def finger_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fingers)


def _need(table: Mapping[str, Any], key: str, kind: type | tuple[type, ...], where: str) -> Any:
    if key not in table:
        raise HandConfigError(f"{where}: missing field {key!r}")
    value = table[key]
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise HandConfigError(f"{where}: field {key!r} must be {names}, got {value!r}")
    return value


def _vector(table: Mapping[str, Any], key: str, where: str, default: list[float] | None = None) -> np.ndarray:
    raw = table.get(key, default)
    if raw is None:
        raise HandConfigError(f"{where}: missing field {key!r}")
    if not (isinstance(raw, list) and len(raw) == 3 and all(isinstance(v, int | float) for v in raw)):
        raise HandConfigError(f"{where}: field {key!r} must be a list of 3 numbers, got {raw!r}")
    vec = np.array(raw, dtype=float)
    if not np.all(np.isfinite(vec)):
        raise HandConfigError(f"{where}: field {key!r} must be finite, got {raw!r}")
    return vec


def _frame(table: Mapping[str, Any], where: str) -> HandFrame:
    origin = _vector(table, "origin", where, [0.0, 0.0, 0.0])
    x, y = _vector(table, "x_axis", where), _vector(table, "y_axis", where)
    nx, ny = np.linalg.norm(x), np.linalg.norm(y)
    if nx < 1e-9 or ny < 1e-9:
        raise HandConfigError(f"{where}: x_axis and y_axis must be non-zero")
    x, y = x / nx, y / ny
    if abs(float(x @ y)) > 1e-6:
        raise HandConfigError(f"{where}: x_axis and y_axis must be perpendicular (cosine {float(x @ y):.3g})")
    rotation = np.column_stack([x, y, np.cross(x, y)])
    rotation.setflags(write=False)
    origin.setflags(write=False)
    return HandFrame(origin, rotation)


def load_hand_config(folder: Path) -> HandConfig:
    """Read `folder/hand.toml`; raise `HandFileError` or `HandConfigError` naming the problem."""
    folder = Path(folder)
    path = folder / "hand.toml"
    if not path.is_file():
        raise HandFileError(f"hand config not found: {path}")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise HandConfigError(f"{path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise HandFileError(f"{path}: cannot read ({exc.strerror})") from None
    where = str(path)
    name = _need(raw, "name", str, where)
    role = raw.get("role", "target")
    if role not in ROLES:
        raise HandConfigError(f"{where}: role must be one of {ROLES}, got {role!r}")
    side = raw.get("side", "right")
    if side not in SIDES:
        raise HandConfigError(f"{where}: side must be one of {SIDES}, got {side!r}")
    urdf = folder / raw.get("urdf", "hand.urdf")
    frame = _frame(_need(raw, "frame", dict, where), f"{where} [frame]")
    fingers = _fingers(_need(raw, "fingers", dict, where), where)
    all_joints = [j for f in fingers for j in f.joints]
    coupled = _coupled(raw.get("coupled", {}), all_joints, where)
    joint_map = _joint_map(raw.get("joint_map", {}), where)
    if role == "target":
        actuated = [j for j in all_joints if j not in coupled]
        missing = [j for j in actuated if j not in joint_map]
        if missing:
            raise HandConfigError(f"{where}: [joint_map] has no entry for actuated joint(s) {missing}")
        extra = [j for j in joint_map if j not in actuated]
        if extra:
            raise HandConfigError(f"{where}: [joint_map] names {extra}, which are not actuated joints of the fingers")
    held = _held(raw.get("held", {}), all_joints, where)
    mapping = raw.get("mapping", {})
    if not isinstance(mapping, dict):
        raise HandConfigError(f"{where}: [mapping] must be a table")
    ros2 = _ros2(
        raw.get("ros2", {}), tuple(j for j in all_joints if j not in coupled), coupled, all_joints, f"{where} [ros2]"
    )
    return HandConfig(
        name=name,
        title=raw.get("title", name),
        role=role,
        approximation=bool(raw.get("approximation", False)),
        folder=folder,
        urdf=urdf,
        frame=frame,
        fingers=tuple(fingers),
        coupled=MappingProxyType(coupled),
        joint_map=MappingProxyType(joint_map),
        mapping=MappingProxyType(mapping),
        held=MappingProxyType(held),
        ros2=ros2,
        side=side,
    )


def _fingers(fingers_raw: dict, where: str) -> tuple[Finger, ...]:
    """The [fingers] tables: names, joints (each in one finger only), tips, bases, sources; a thumb among them."""
    if not fingers_raw:
        raise HandConfigError(f"{where}: [fingers] must name at least one finger")
    fingers = []
    for fname, ftable in fingers_raw.items():
        fwhere = f"{where} [fingers.{fname}]"
        if fname not in FINGER_NAMES:
            raise HandConfigError(f"{fwhere}: finger name must be one of {FINGER_NAMES}")
        if not isinstance(ftable, dict):
            raise HandConfigError(f"{fwhere}: must be a table")
        joints = _need(ftable, "joints", list, fwhere)
        if not joints or not all(isinstance(j, str) for j in joints):
            raise HandConfigError(f"{fwhere}: joints must be a non-empty list of joint names")
        source = ftable.get("source", fname)
        if source not in FINGER_NAMES:
            raise HandConfigError(f"{fwhere}: source must be one of {FINGER_NAMES}, got {source!r}")
        placement: dict[str, tuple[float, float, float]] = {}
        for key in ("tip_offset", "tip_rpy"):
            if key in ftable:
                x, y, z = _vector(ftable, key, fwhere)  # three numbers: _vector checks it
                placement[key] = (float(x), float(y), float(z))
        fingers.append(
            Finger(
                fname,
                tuple(joints),
                ftable.get("tip", f"{fname}_tip"),
                ftable.get("base", f"{fname}_base"),
                source,
                **placement,
            )
        )
    if "thumb" not in fingers_raw:
        raise HandConfigError(f"{where}: a hand needs a thumb (the mapping opposes every finger to it)")
    all_joints = [j for f in fingers for j in f.joints]
    if len(set(all_joints)) != len(all_joints):
        raise HandConfigError(f"{where}: a joint is listed in more than one finger")
    return tuple(fingers)


def _coupled(tables: dict, all_joints: list[str], where: str) -> dict[str, tuple[str, float, float]]:
    """[coupled]: joint -> (driver, multiplier, offset), both joints of the fingers."""
    coupled = {}
    for joint, table in tables.items():
        cwhere = f"{where} [coupled.{joint}]"
        if not isinstance(table, dict):
            raise HandConfigError(f"{cwhere}: must be a table {{ driver = ..., multiplier = ..., offset = ... }}")
        driver = _need(table, "driver", str, cwhere)
        mult, off = table.get("multiplier", 1.0), table.get("offset", 0.0)
        if not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in (mult, off)):
            raise HandConfigError(f"{cwhere}: multiplier and offset must be finite numbers")
        mult, off = float(mult), float(off)
        if joint not in all_joints or driver not in all_joints:
            raise HandConfigError(f"{cwhere}: joint and driver must be joints of the fingers")
        coupled[joint] = (driver, mult, off)
    return coupled


def _joint_map(entries: dict, where: str) -> dict[str, JointMapEntry]:
    """[joint_map]: target joint -> the primary joint it copies, with scale and offset."""
    joint_map = {}
    for joint, entry in entries.items():
        mwhere = f"{where} [joint_map] {joint}"
        if isinstance(entry, str):
            entry = {"from": entry}
        if not isinstance(entry, dict):
            raise HandConfigError(f"{mwhere}: must be a primary joint name or a table with 'from'")
        scale, offset = entry.get("scale", 1.0), entry.get("offset", 0.0)
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in (scale, offset)):
            raise HandConfigError(f"{mwhere}: scale and offset must be finite numbers")
        joint_map[joint] = JointMapEntry(_need(entry, "from", str, mwhere), float(scale), float(offset))
    return joint_map


def _held(held_raw: object, all_joints: list[str], where: str) -> dict[str, float]:
    """[held]: joints outside the fingers (a wrist) held at an angle [rad]."""
    if not isinstance(held_raw, dict):
        raise HandConfigError(f"{where}: [held] must be a table of joint = angle [rad]")
    held = {}
    for joint, value in held_raw.items():
        if not (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)):
            raise HandConfigError(f"{where} [held] {joint}: must be a finite angle [rad], got {value!r}")
        if joint in all_joints:
            raise HandConfigError(f"{where} [held] {joint}: a joint of a finger cannot be held")
        held[joint] = float(value)
    return held


ROS2_FIELDS = ("joint_names", "joint_order")


def _ros2(
    table: object, actuated: tuple[str, ...], coupled: Mapping[str, object], all_joints: list[str], where: str
) -> Ros2Joints:
    """[ros2]: `joint_names` (URDF joint -> ROS name, for the joints a driver renames) and `joint_order` (the ROS
    names in the driver's order); each name a driver sees must be one actuated joint's, once."""
    if not isinstance(table, dict):
        raise HandConfigError(f"{where}: must be a table with {' and/or '.join(ROS2_FIELDS)}")
    unknown = [k for k in table if k not in ROS2_FIELDS]
    if unknown:
        raise HandConfigError(f"{where}: unknown field(s) {unknown}; expected {', '.join(ROS2_FIELDS)}")
    renames = table.get("joint_names", {})
    if not isinstance(renames, dict):
        raise HandConfigError(f'{where}: joint_names must be a table of URDF joint = "ROS name"')
    for joint, ros_name in renames.items():
        if joint in coupled:
            raise HandConfigError(
                f"{where}: joint_names.{joint}: a coupled joint follows its driver; commands carry only the actuated "
                f"joints {list(actuated)}"
            )
        if joint not in actuated:
            kind = "a joint of no finger" if joint not in all_joints else "not actuated"
            raise HandConfigError(
                f"{where}: joint_names.{joint}: unknown URDF joint ({kind}); actuated: {list(actuated)}"
            )
        if not isinstance(ros_name, str) or not ros_name:
            raise HandConfigError(f"{where}: joint_names.{joint} must be a non-empty string, got {ros_name!r}")
    names = [renames.get(j, j) for j in actuated]
    seen: dict[str, str] = {}
    for joint, ros_name in zip(actuated, names):
        if ros_name in seen:
            raise HandConfigError(
                f"{where}: joint_names: duplicate ROS name {ros_name!r} (joints {seen[ros_name]!r} and {joint!r})"
            )
        seen[ros_name] = joint
    order_raw = table.get("joint_order")
    if order_raw is None:
        return Ros2Joints(tuple(names), tuple(range(len(names))))
    if not isinstance(order_raw, list) or not all(isinstance(n, str) for n in order_raw):
        raise HandConfigError(f"{where}: joint_order must be a list of ROS joint names, got {order_raw!r}")
    index = {n: i for i, n in enumerate(names)}
    strangers = [n for n in order_raw if n not in index]
    if strangers:
        raise HandConfigError(
            f"{where}: joint_order names {strangers}, which are not ROS names of actuated joints {names}"
        )
    twice = sorted({n for n in order_raw if order_raw.count(n) > 1})
    if twice:
        raise HandConfigError(f"{where}: joint_order lists {twice} more than once")
    missing = [n for n in names if n not in order_raw]
    if missing:
        raise HandConfigError(f"{where}: joint_order leaves out {missing}")
    return Ros2Joints(tuple(order_raw), tuple(index[n] for n in order_raw))
