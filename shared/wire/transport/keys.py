"""Every key expression of a session, in one place.

handmap/<session>/ph/joints              primary-hand frames            HandJoints    reliable stream
handmap/<session>/ph/keypoints           a hand tracker's 3-D keypoints HandKeypoints reliable stream
handmap/<session>/ph/fit                 how each keypoint frame fitted KeypointFit   reliable stream
handmap/<session>/ph/tf                  PH link poses for viewers      FrameTransforms latest value
handmap/<session>/ph/left/<stream>       the same four of the left PH (the keys above are the right PH's)
handmap/<session>/th/<hand>/command      mapper → simulator             JointCommand  latest value
handmap/<session>/th/<hand>/mapping      k, targets, residuals, time    MappingInfo   reliable stream
handmap/<session>/th/<hand>/state        simulated joints, tips, touch  HandState     reliable stream
handmap/<session>/th/<hand>/tf           link poses for viewers         FrameTransforms latest value
handmap/<session>/batch/<key>            the observers' copy of <key>   MessageBatch  reliable, ≤ 10 ms late
handmap/<session>/control                start/stop, parameters         Control       reliable
handmap/<session>/status/<service>       counters, rejections           ServiceStatus reliable, 1 Hz
handmap/<session>/alive/<service>        liveliness tokens
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from google.protobuf.message import Message

from shared.core.errors import ParameterError
from shared.core.sides import check_side
from shared.wire.messages import (
    Control,
    HandJoints,
    HandKeypoints,
    HandState,
    JointCommand,
    KeypointFit,
    MappingInfo,
    ServiceStatus,
)

ROOT = "handmap"
DEFAULT_SESSION = "default"
# Streams: a key below handmap/<session>/, what the nodes take in and give out (`shared.nodes.base.Envelope`).
PH_JOINTS = "ph/joints"
PH_KEYPOINTS = "ph/keypoints"
PH_FIT = "ph/fit"
PH_TF = "ph/tf"
CONTROL = "control"
PH_KINDS = ("joints", "keypoints", "fit", "tf")
_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")


def check_name(value: str, what: str) -> str:
    """A session, hand or service name must be one key chunk: no '/', wildcards or other reserved characters."""
    if not _NAME.match(value or ""):
        raise ParameterError(f"{what} {value!r} must be non-empty and use only letters, digits, '_', '-' and '.'")
    return value


def ph(side: str, kind: str) -> str:
    """The stream of one side's primary hand (`kind`: joints, keypoints, fit or tf): `ph/<kind>` for the right PH,
    `ph/left/<kind>` for the left. The right PH keeps the keys that sessions had before there were two sides, so
    that tools subscribed to them and recordings made before go on as they were."""
    if kind not in PH_KINDS:
        raise ParameterError(f"primary-hand stream {kind!r}: expected one of {', '.join(PH_KINDS)}")
    return f"ph/{kind}" if check_side(side) == "right" else f"ph/{side}/{kind}"


def ph_side(stream: str) -> tuple[str, str] | None:
    """(side, kind) of a primary-hand stream (`ph/joints` → right, `ph/left/joints` → left), else None."""
    parts = stream.split("/")
    if len(parts) == 2 and parts[0] == "ph" and parts[1] in PH_KINDS:
        return "right", parts[1]
    if len(parts) == 3 and parts[0] == "ph" and parts[1] == "left" and parts[2] in PH_KINDS:
        return "left", parts[2]
    return None


def th(hand: str, stream: str) -> str:
    """The stream `th/<hand>/<stream>` of a target hand (`stream`: command, mapping, state or tf)."""
    return f"th/{check_name(hand, 'hand name')}/{stream}"


def stream_matches(pattern: str, stream: str) -> bool:
    """Whether `stream` is one of `pattern`'s: chunks equal or `*`, or a trailing `**` for any rest."""
    want, have = pattern.split("/"), stream.split("/")
    if want[-1] == "**":
        return len(have) >= len(want) - 1 and all(w in ("*", h) for w, h in zip(want[:-1], have, strict=False))
    return len(want) == len(have) and all(w in ("*", h) for w, h in zip(want, have, strict=True))


@dataclass(frozen=True)
class Keys:
    session: str = DEFAULT_SESSION

    def __post_init__(self) -> None:
        check_name(self.session, "session name")

    @property
    def prefix(self) -> str:
        return f"{ROOT}/{self.session}"

    @property
    def everything(self) -> str:
        return f"{self.prefix}/**"

    def key(self, stream: str) -> str:
        """The key of a stream of this session."""
        return f"{self.prefix}/{stream}"

    def stream(self, key: str) -> str:
        """The stream of a key of this session (what follows `handmap/<session>/`)."""
        if not key.startswith(self.prefix + "/"):
            raise ParameterError(f"{key!r} is not a key of session {self.session!r}")
        return key[len(self.prefix) + 1 :]

    @property
    def ph_joints(self) -> str:
        return f"{self.prefix}/ph/joints"

    @property
    def ph_keypoints(self) -> str:
        return f"{self.prefix}/ph/keypoints"

    @property
    def ph_fit(self) -> str:
        return f"{self.prefix}/ph/fit"

    @property
    def ph_tf(self) -> str:
        return f"{self.prefix}/ph/tf"

    def command(self, hand: str) -> str:
        return f"{self.prefix}/th/{check_name(hand, 'hand name')}/command"

    def mapping(self, hand: str) -> str:
        return f"{self.prefix}/th/{check_name(hand, 'hand name')}/mapping"

    def state(self, hand: str) -> str:
        return f"{self.prefix}/th/{check_name(hand, 'hand name')}/state"

    def tf(self, hand: str) -> str:
        return f"{self.prefix}/th/{check_name(hand, 'hand name')}/tf"

    @property
    def control(self) -> str:
        return f"{self.prefix}/control"

    def alive(self, service: str) -> str:
        return f"{self.prefix}/alive/{check_name(service, 'service name')}"

    def status(self, service: str) -> str:
        return f"{self.prefix}/status/{check_name(service, 'service name')}"

    @property
    def status_all(self) -> str:
        return f"{self.prefix}/status/*"

    @property
    def alive_all(self) -> str:
        return f"{self.prefix}/alive/*"

    @property
    def observed(self) -> tuple[str, ...]:
        """What the observers (recorder, metrics logger) subscribe to: the batches of the command-rate streams and
        every other stream itself."""
        return (f"{self.prefix}/batch/**", *(f"{self.prefix}/{stream}" for stream in OBSERVED_DIRECTLY))

    @property
    def observed_without_transforms(self) -> tuple[str, ...]:
        """`observed` but the link transforms (`ph/tf`, `th/*/tf`: a few KB each, 100 Hz a hand), which the metrics
        logger's figures and views do not use."""
        return tuple(key for key in self.observed if not key.endswith("/tf"))

    def all_th(self, stream: str) -> str:
        """Wildcard over every target hand: `stream` is command, mapping, state or tf."""
        return f"{self.prefix}/th/*/{stream}"

    def message_type(self, key: str) -> type[Message] | None:
        """The message type published on a key of this session, or None for keys that carry no data."""
        return _message_type(self.prefix, key)


@functools.lru_cache(maxsize=4096)  # an observer asks for every message; a session has a few dozen keys
def _message_type(prefix: str, key: str) -> type[Message] | None:
    rest = key.removeprefix(prefix + "/")
    if rest == key:
        return None
    if rest.startswith("ph/"):
        side_kind = ph_side(rest)
        return PH_STREAM_TYPES[side_kind[1]] if side_kind else None
    if rest == "control":
        return Control
    parts = rest.split("/")
    if len(parts) == 2 and parts[0] == "status":
        return ServiceStatus
    if len(parts) == 3 and parts[0] == "th":
        return STREAM_TYPES.get(parts[2])
    return None


PH_STREAM_TYPES: dict[str, type[Message]] = {
    "joints": HandJoints,
    "keypoints": HandKeypoints,
    "fit": KeypointFit,
    "tf": FrameTransforms,
}

STREAM_TYPES: dict[str, type[Message]] = {
    "command": JointCommand,
    "mapping": MappingInfo,
    "state": HandState,
    "tf": FrameTransforms,
}


# The command-rate streams. Their publishers (`channels.Outlet`) also send the observers a copy in batches on
# handmap/<session>/batch/<stream>, so that an observer receives a hundred batches a second, not a thousand
# messages, whatever the command rate. A process of another kind publishing one of these streams sends its batches
# too (an `Outlet` does), or its messages are neither recorded nor in the figures.
BATCHED_STREAMS = ("ph/joints", "ph/left/joints", "th/*/command", "th/*/mapping")
# What the observers receive message by message: every other stream (at a person's, a tracker's or the state's
# rate; some published by processes outside handmap, such as a tracker's keypoints).
_STREAMS = (
    *(ph(side, kind) for side in ("right", "left") for kind in PH_KINDS),
    *(f"th/*/{s}" for s in STREAM_TYPES),
    "control",
    "status/*",
)
OBSERVED_DIRECTLY = tuple(stream for stream in _STREAMS if stream not in BATCHED_STREAMS)
BATCH = "batch"


def batch_key(key: str) -> str | None:
    """`handmap/<session>/batch/<stream>` for a key of a batched stream, else None."""
    parts = key.split("/")
    if len(parts) < 4 or parts[0] != ROOT:
        return None
    stream = parts[2:]
    for pattern in BATCHED_STREAMS:
        chunks = pattern.split("/")
        if len(chunks) == len(stream) and all(c in ("*", s) for c, s in zip(chunks, stream, strict=True)):
            return f"{ROOT}/{parts[1]}/{BATCH}/{'/'.join(stream)}"
    return None


def unbatched_key(key: str) -> str | None:
    """The stream's own key of a batch key `handmap/<session>/batch/<stream>`, else None."""
    parts = key.split("/", 3)
    return f"{ROOT}/{parts[1]}/{parts[3]}" if len(parts) == 4 and parts[0] == ROOT and parts[2] == BATCH else None


def th_stream(key: str) -> tuple[str, str] | None:
    """(hand, stream) of a target-hand key `handmap/<session>/th/<hand>/<stream>` of any session, else None."""
    parts = key.split("/")
    return (parts[3], parts[4]) if len(parts) == 5 and parts[0] == ROOT and parts[2] == "th" else None


def ph_stream(key: str) -> str | None:
    """The kind of a primary-hand key of any session, either side (joints, tf, ...), else None."""
    side_kind = ph_key_side(key)
    return side_kind[1] if side_kind else None


def ph_key_side(key: str) -> tuple[str, str] | None:
    """(side, kind) of a primary-hand key `handmap/<session>/ph/[left/]<kind>` of any session, else None."""
    parts = key.split("/", 2)
    return ph_side(parts[2]) if len(parts) == 3 and parts[0] == ROOT else None
