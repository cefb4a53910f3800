from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Header(_message.Message):
    __slots__ = ("schema_version", "seq", "stamp_ns", "publisher", "message_type")
    SCHEMA_VERSION_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    PUBLISHER_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_TYPE_FIELD_NUMBER: _ClassVar[int]
    schema_version: int
    seq: int
    stamp_ns: int
    publisher: str
    message_type: str
    def __init__(self, schema_version: _Optional[int] = ..., seq: _Optional[int] = ..., stamp_ns: _Optional[int] = ..., publisher: _Optional[str] = ..., message_type: _Optional[str] = ...) -> None: ...

class Lineage(_message.Message):
    __slots__ = ("source_seq", "source_stamp_ns", "mapper_received_ns", "mapper_compute_ns")
    SOURCE_SEQ_FIELD_NUMBER: _ClassVar[int]
    SOURCE_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    MAPPER_RECEIVED_NS_FIELD_NUMBER: _ClassVar[int]
    MAPPER_COMPUTE_NS_FIELD_NUMBER: _ClassVar[int]
    source_seq: int
    source_stamp_ns: int
    mapper_received_ns: int
    mapper_compute_ns: int
    def __init__(self, source_seq: _Optional[int] = ..., source_stamp_ns: _Optional[int] = ..., mapper_received_ns: _Optional[int] = ..., mapper_compute_ns: _Optional[int] = ...) -> None: ...

class HandJoints(_message.Message):
    __slots__ = ("header", "hand", "joint_names", "positions", "scenario", "scenario_time_s", "lineage", "side")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    HAND_FIELD_NUMBER: _ClassVar[int]
    JOINT_NAMES_FIELD_NUMBER: _ClassVar[int]
    POSITIONS_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_TIME_S_FIELD_NUMBER: _ClassVar[int]
    LINEAGE_FIELD_NUMBER: _ClassVar[int]
    SIDE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    hand: str
    joint_names: _containers.RepeatedScalarFieldContainer[str]
    positions: _containers.RepeatedScalarFieldContainer[float]
    scenario: str
    scenario_time_s: float
    lineage: Lineage
    side: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., hand: _Optional[str] = ..., joint_names: _Optional[_Iterable[str]] = ..., positions: _Optional[_Iterable[float]] = ..., scenario: _Optional[str] = ..., scenario_time_s: _Optional[float] = ..., lineage: _Optional[_Union[Lineage, _Mapping]] = ..., side: _Optional[str] = ...) -> None: ...

class HandKeypoints(_message.Message):
    __slots__ = ("header", "side", "layout", "positions_m", "confidence", "capture_stamp_ns", "no_hand")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SIDE_FIELD_NUMBER: _ClassVar[int]
    LAYOUT_FIELD_NUMBER: _ClassVar[int]
    POSITIONS_M_FIELD_NUMBER: _ClassVar[int]
    CONFIDENCE_FIELD_NUMBER: _ClassVar[int]
    CAPTURE_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    NO_HAND_FIELD_NUMBER: _ClassVar[int]
    header: Header
    side: str
    layout: str
    positions_m: _containers.RepeatedScalarFieldContainer[float]
    confidence: _containers.RepeatedScalarFieldContainer[float]
    capture_stamp_ns: int
    no_hand: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., side: _Optional[str] = ..., layout: _Optional[str] = ..., positions_m: _Optional[_Iterable[float]] = ..., confidence: _Optional[_Iterable[float]] = ..., capture_stamp_ns: _Optional[int] = ..., no_hand: _Optional[bool] = ...) -> None: ...

class KeypointFit(_message.Message):
    __slots__ = ("header", "lineage", "input", "fit_us", "keypoints_m", "fitted_m", "residual_m", "human_distance_m", "ph_distance_m", "calibrating", "side")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LINEAGE_FIELD_NUMBER: _ClassVar[int]
    INPUT_FIELD_NUMBER: _ClassVar[int]
    FIT_US_FIELD_NUMBER: _ClassVar[int]
    KEYPOINTS_M_FIELD_NUMBER: _ClassVar[int]
    FITTED_M_FIELD_NUMBER: _ClassVar[int]
    RESIDUAL_M_FIELD_NUMBER: _ClassVar[int]
    HUMAN_DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    PH_DISTANCE_M_FIELD_NUMBER: _ClassVar[int]
    CALIBRATING_FIELD_NUMBER: _ClassVar[int]
    SIDE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    lineage: Lineage
    input: str
    fit_us: float
    keypoints_m: _containers.RepeatedScalarFieldContainer[float]
    fitted_m: _containers.RepeatedScalarFieldContainer[float]
    residual_m: _containers.RepeatedScalarFieldContainer[float]
    human_distance_m: _containers.RepeatedScalarFieldContainer[float]
    ph_distance_m: _containers.RepeatedScalarFieldContainer[float]
    calibrating: bool
    side: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., lineage: _Optional[_Union[Lineage, _Mapping]] = ..., input: _Optional[str] = ..., fit_us: _Optional[float] = ..., keypoints_m: _Optional[_Iterable[float]] = ..., fitted_m: _Optional[_Iterable[float]] = ..., residual_m: _Optional[_Iterable[float]] = ..., human_distance_m: _Optional[_Iterable[float]] = ..., ph_distance_m: _Optional[_Iterable[float]] = ..., calibrating: _Optional[bool] = ..., side: _Optional[str] = ...) -> None: ...

class JointCommand(_message.Message):
    __slots__ = ("header", "lineage", "hand", "positions", "stale")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LINEAGE_FIELD_NUMBER: _ClassVar[int]
    HAND_FIELD_NUMBER: _ClassVar[int]
    POSITIONS_FIELD_NUMBER: _ClassVar[int]
    STALE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    lineage: Lineage
    hand: str
    positions: _containers.RepeatedScalarFieldContainer[float]
    stale: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., lineage: _Optional[_Union[Lineage, _Mapping]] = ..., hand: _Optional[str] = ..., positions: _Optional[_Iterable[float]] = ..., stale: _Optional[bool] = ...) -> None: ...

class Vector3(_message.Message):
    __slots__ = ("x", "y", "z")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class Quaternion(_message.Message):
    __slots__ = ("x", "y", "z", "w")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    W_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    w: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ..., w: _Optional[float] = ...) -> None: ...

class FingerMapping(_message.Message):
    __slots__ = ("finger", "k", "target", "position_residual_m", "orientation_residual_rad")
    FINGER_FIELD_NUMBER: _ClassVar[int]
    K_FIELD_NUMBER: _ClassVar[int]
    TARGET_FIELD_NUMBER: _ClassVar[int]
    POSITION_RESIDUAL_M_FIELD_NUMBER: _ClassVar[int]
    ORIENTATION_RESIDUAL_RAD_FIELD_NUMBER: _ClassVar[int]
    finger: str
    k: float
    target: Vector3
    position_residual_m: float
    orientation_residual_rad: float
    def __init__(self, finger: _Optional[str] = ..., k: _Optional[float] = ..., target: _Optional[_Union[Vector3, _Mapping]] = ..., position_residual_m: _Optional[float] = ..., orientation_residual_rad: _Optional[float] = ...) -> None: ...

class MappingInfo(_message.Message):
    __slots__ = ("header", "lineage", "hand", "mode", "fingers", "ik_iterations", "converged", "compute_ns", "primary_positions", "parameters_json", "primary_hand", "collision_step", "collision_changed", "collision_change_rad", "collision_closest_m")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LINEAGE_FIELD_NUMBER: _ClassVar[int]
    HAND_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    FINGERS_FIELD_NUMBER: _ClassVar[int]
    IK_ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    CONVERGED_FIELD_NUMBER: _ClassVar[int]
    COMPUTE_NS_FIELD_NUMBER: _ClassVar[int]
    PRIMARY_POSITIONS_FIELD_NUMBER: _ClassVar[int]
    PARAMETERS_JSON_FIELD_NUMBER: _ClassVar[int]
    PRIMARY_HAND_FIELD_NUMBER: _ClassVar[int]
    COLLISION_STEP_FIELD_NUMBER: _ClassVar[int]
    COLLISION_CHANGED_FIELD_NUMBER: _ClassVar[int]
    COLLISION_CHANGE_RAD_FIELD_NUMBER: _ClassVar[int]
    COLLISION_CLOSEST_M_FIELD_NUMBER: _ClassVar[int]
    header: Header
    lineage: Lineage
    hand: str
    mode: str
    fingers: _containers.RepeatedCompositeFieldContainer[FingerMapping]
    ik_iterations: int
    converged: bool
    compute_ns: int
    primary_positions: _containers.RepeatedScalarFieldContainer[float]
    parameters_json: str
    primary_hand: str
    collision_step: bool
    collision_changed: bool
    collision_change_rad: float
    collision_closest_m: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., lineage: _Optional[_Union[Lineage, _Mapping]] = ..., hand: _Optional[str] = ..., mode: _Optional[str] = ..., fingers: _Optional[_Iterable[_Union[FingerMapping, _Mapping]]] = ..., ik_iterations: _Optional[int] = ..., converged: _Optional[bool] = ..., compute_ns: _Optional[int] = ..., primary_positions: _Optional[_Iterable[float]] = ..., parameters_json: _Optional[str] = ..., primary_hand: _Optional[str] = ..., collision_step: _Optional[bool] = ..., collision_changed: _Optional[bool] = ..., collision_change_rad: _Optional[float] = ..., collision_closest_m: _Optional[float] = ...) -> None: ...

class FingerState(_message.Message):
    __slots__ = ("finger", "tip_position", "tip_orientation", "touching", "normal_force_n")
    FINGER_FIELD_NUMBER: _ClassVar[int]
    TIP_POSITION_FIELD_NUMBER: _ClassVar[int]
    TIP_ORIENTATION_FIELD_NUMBER: _ClassVar[int]
    TOUCHING_FIELD_NUMBER: _ClassVar[int]
    NORMAL_FORCE_N_FIELD_NUMBER: _ClassVar[int]
    finger: str
    tip_position: Vector3
    tip_orientation: Quaternion
    touching: _containers.RepeatedScalarFieldContainer[str]
    normal_force_n: float
    def __init__(self, finger: _Optional[str] = ..., tip_position: _Optional[_Union[Vector3, _Mapping]] = ..., tip_orientation: _Optional[_Union[Quaternion, _Mapping]] = ..., touching: _Optional[_Iterable[str]] = ..., normal_force_n: _Optional[float] = ...) -> None: ...

class CommandReceipt(_message.Message):
    __slots__ = ("command_seq", "command_stamp_ns", "received_ns", "lineage")
    COMMAND_SEQ_FIELD_NUMBER: _ClassVar[int]
    COMMAND_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    RECEIVED_NS_FIELD_NUMBER: _ClassVar[int]
    LINEAGE_FIELD_NUMBER: _ClassVar[int]
    command_seq: int
    command_stamp_ns: int
    received_ns: int
    lineage: Lineage
    def __init__(self, command_seq: _Optional[int] = ..., command_stamp_ns: _Optional[int] = ..., received_ns: _Optional[int] = ..., lineage: _Optional[_Union[Lineage, _Mapping]] = ...) -> None: ...

class HandState(_message.Message):
    __slots__ = ("header", "hand", "positions", "fingers", "receipts", "physics_steps", "command_stale", "sim_time_s", "measured_by", "measured_stamp_ns", "state_stale", "self_contacts")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    HAND_FIELD_NUMBER: _ClassVar[int]
    POSITIONS_FIELD_NUMBER: _ClassVar[int]
    FINGERS_FIELD_NUMBER: _ClassVar[int]
    RECEIPTS_FIELD_NUMBER: _ClassVar[int]
    PHYSICS_STEPS_FIELD_NUMBER: _ClassVar[int]
    COMMAND_STALE_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_S_FIELD_NUMBER: _ClassVar[int]
    MEASURED_BY_FIELD_NUMBER: _ClassVar[int]
    MEASURED_STAMP_NS_FIELD_NUMBER: _ClassVar[int]
    STATE_STALE_FIELD_NUMBER: _ClassVar[int]
    SELF_CONTACTS_FIELD_NUMBER: _ClassVar[int]
    header: Header
    hand: str
    positions: _containers.RepeatedScalarFieldContainer[float]
    fingers: _containers.RepeatedCompositeFieldContainer[FingerState]
    receipts: _containers.RepeatedCompositeFieldContainer[CommandReceipt]
    physics_steps: int
    command_stale: bool
    sim_time_s: float
    measured_by: str
    measured_stamp_ns: int
    state_stale: bool
    self_contacts: _containers.RepeatedCompositeFieldContainer[SelfContact]
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., hand: _Optional[str] = ..., positions: _Optional[_Iterable[float]] = ..., fingers: _Optional[_Iterable[_Union[FingerState, _Mapping]]] = ..., receipts: _Optional[_Iterable[_Union[CommandReceipt, _Mapping]]] = ..., physics_steps: _Optional[int] = ..., command_stale: _Optional[bool] = ..., sim_time_s: _Optional[float] = ..., measured_by: _Optional[str] = ..., measured_stamp_ns: _Optional[int] = ..., state_stale: _Optional[bool] = ..., self_contacts: _Optional[_Iterable[_Union[SelfContact, _Mapping]]] = ...) -> None: ...

class SelfContact(_message.Message):
    __slots__ = ("link_a", "link_b", "depth_m", "position")
    LINK_A_FIELD_NUMBER: _ClassVar[int]
    LINK_B_FIELD_NUMBER: _ClassVar[int]
    DEPTH_M_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    link_a: str
    link_b: str
    depth_m: float
    position: Vector3
    def __init__(self, link_a: _Optional[str] = ..., link_b: _Optional[str] = ..., depth_m: _Optional[float] = ..., position: _Optional[_Union[Vector3, _Mapping]] = ...) -> None: ...

class Control(_message.Message):
    __slots__ = ("header", "action", "scenario", "parameters_json", "mode", "hand")
    class Action(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        ACTION_UNSPECIFIED: _ClassVar[Control.Action]
        START: _ClassVar[Control.Action]
        STOP: _ClassVar[Control.Action]
        SET_PARAMETERS: _ClassVar[Control.Action]
    ACTION_UNSPECIFIED: Control.Action
    START: Control.Action
    STOP: Control.Action
    SET_PARAMETERS: Control.Action
    HEADER_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    SCENARIO_FIELD_NUMBER: _ClassVar[int]
    PARAMETERS_JSON_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    HAND_FIELD_NUMBER: _ClassVar[int]
    header: Header
    action: Control.Action
    scenario: str
    parameters_json: str
    mode: str
    hand: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., action: _Optional[_Union[Control.Action, str]] = ..., scenario: _Optional[str] = ..., parameters_json: _Optional[str] = ..., mode: _Optional[str] = ..., hand: _Optional[str] = ...) -> None: ...

class ServiceStatus(_message.Message):
    __slots__ = ("header", "service", "rejected", "counters", "uptime_s", "final", "started_ns")
    class RejectedEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    class CountersEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: int
        def __init__(self, key: _Optional[str] = ..., value: _Optional[int] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    REJECTED_FIELD_NUMBER: _ClassVar[int]
    COUNTERS_FIELD_NUMBER: _ClassVar[int]
    UPTIME_S_FIELD_NUMBER: _ClassVar[int]
    FINAL_FIELD_NUMBER: _ClassVar[int]
    STARTED_NS_FIELD_NUMBER: _ClassVar[int]
    header: Header
    service: str
    rejected: _containers.ScalarMap[str, int]
    counters: _containers.ScalarMap[str, int]
    uptime_s: float
    final: bool
    started_ns: int
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., service: _Optional[str] = ..., rejected: _Optional[_Mapping[str, int]] = ..., counters: _Optional[_Mapping[str, int]] = ..., uptime_s: _Optional[float] = ..., final: _Optional[bool] = ..., started_ns: _Optional[int] = ...) -> None: ...

class MessageBatch(_message.Message):
    __slots__ = ("payloads",)
    PAYLOADS_FIELD_NUMBER: _ClassVar[int]
    payloads: _containers.RepeatedScalarFieldContainer[bytes]
    def __init__(self, payloads: _Optional[_Iterable[bytes]] = ...) -> None: ...
