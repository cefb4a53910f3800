"""Every Rerun entity path and transform-frame name handmap writes, in one place.

Planned so that one look at the default blueprint (`shared.apps.viewer.blueprint`) answers three questions: do the
tips meet (the 3-D view: hands, targets, object, contacts; which tips touch), how fast is it (latency
percentiles, stream rates), is anything late (p99 / max and the raw stage latencies). Entity tree of a recording (all
on two timelines: `time`, the wall-clock timestamp taken from the messages, and `session`, the same stamp as the
duration since the session's first message, which the plots and the time panel use):

    /hands/<hand>                           root of one hand (the URDF loader's CoordinateFrame, static)
    /hands/<hand>/collision_geometries/...  the URDF's boxes, cylinders and spheres (static, from Rerun's loader)
    /hands/<hand>/tf_static                 the URDF's joint origins as named-frame transforms (static)
    /hands/<hand>/placement                 world -> hand frame -> URDF root link (static)
    /hands/<hand>/joints                    one Transform3D row per revolute joint per pose update (temporal)
    /hands/<hand>/tip_targets               fingertip targets of the fingers with k > 0, hand frame (temporal)
    /hands/<hand>/object                    the scenario's object where the simulator has it, hand frame (temporal)
    /hands/<hand>/contacts                  the fingertips that touch something, sized by force (temporal)
    /hands/<hand>/self_contacts             where two of the hand's links touch (self-collision), red (temporal)
    /hands/<hand>/label                     the hand's title below its wrist (static)
    /gains/<hand>                           transition gain k [1], one series per finger ("<hand> <finger>")
    /contact_force/<hand>                   contact normal force [N], one series per finger ("<hand> <finger>")
    /touching/<hand>                        whether each tip touches anything [lane]: finger i at i, i + 0.7 touching
    /latency/typical[/<hand>]               end-to-end latency [µs], p50 / p90 over each 0.5 s of messages
    /latency/worst[/<hand>]                 end-to-end latency [µs], p99 / max over each 0.5 s of messages
    /latency/stages[/<hand>]                every command's latency [µs], one series per stage
    /rates/<stream>                         achieved stream rate [Hz] (one series per data stream)
    /rates/status/<service>                 the services' 1 Hz status streams (kept out of the rate view)
    /keypoints/placement                    world -> the keypoints' palm frame, beside the hands (static)
    /keypoints/points                       a tracker's keypoints as the fit saw them, palm frame (temporal)
    /keypoints/bones                        the same points joined bone by bone (temporal)
    /keypoints/fitted                       the person-scaled PH model's points at the fitted angles (temporal)
    /fit/residual                           fit residual [mm]: median and max over the fitted points (scalars)

Transform frames are named `<hand>/<link>` for URDF links and `<hand>/hand_frame` for the hand frame of hand.toml
(x along the knuckles towards the index, y towards the fingers, z out of the palm); `tf#/` is Rerun's implicit
frame of the entity root `/`, which the 3D view is drawn in.
"""

from __future__ import annotations

import re

from shared.core.errors import ParameterError

TIMELINE = "time"  # Rerun timeline: wall-clock timestamps [ns] carried by the messages
# Rerun timeline: the same stamps as a duration since the session's first message [s], what the plots' axes show
SESSION_TIMELINE = "session"
WORLD_FRAME = "tf#/"  # Rerun's implicit frame of the entity root "/"

HANDS = "/hands"
GAINS = "/gains"
CONTACT_FORCE = "/contact_force"
TOUCHING = "/touching"
LATENCY = "/latency"
LATENCY_TYPICAL = f"{LATENCY}/typical"
LATENCY_WORST = f"{LATENCY}/worst"
LATENCY_STAGES = f"{LATENCY}/stages"
RATES = "/rates"
STATUS_RATES = f"{RATES}/status"  # the status streams' rates: logged, but not drawn in the rate view
KEYPOINTS = "/keypoints"
KEYPOINT_PLACEMENT = f"{KEYPOINTS}/placement"
KEYPOINT_POINTS = f"{KEYPOINTS}/points"
KEYPOINT_BONES = f"{KEYPOINTS}/bones"
KEYPOINT_FITTED = f"{KEYPOINTS}/fitted"
FIT = "/fit"
FIT_RESIDUAL = f"{FIT}/residual"
KEYPOINT_FRAME = "keypoints/palm"  # the palm frame of the keypoints (the PH hand frame's axes, wrist at 0)

_NAME = re.compile(r"^[A-Za-z0-9_.\-]+$")


def _part(name: str, what: str) -> str:
    """`name` if it is usable as one entity-path part and frame-name part, else `ParameterError`."""
    if not isinstance(name, str) or not _NAME.match(name):
        raise ParameterError(f"{what} {name!r} must be a non-empty name of letters, digits, '_', '.' or '-'")
    return name


def hand(hand_name: str) -> str:
    return f"{HANDS}/{_part(hand_name, 'hand name')}"


def hand_geometry(hand_name: str) -> str:
    """Where Rerun's URDF loader puts the link geometry of a hand."""
    return f"{hand(hand_name)}/collision_geometries"


def hand_tf_static(hand_name: str) -> str:
    return f"{hand(hand_name)}/tf_static"


def hand_placement(hand_name: str) -> str:
    return f"{hand(hand_name)}/placement"


def hand_joints(hand_name: str) -> str:
    return f"{hand(hand_name)}/joints"


def tip_targets(hand_name: str) -> str:
    return f"{hand(hand_name)}/tip_targets"


def hand_object(hand_name: str) -> str:
    return f"{hand(hand_name)}/object"


def hand_contacts(hand_name: str) -> str:
    return f"{hand(hand_name)}/contacts"


def hand_self_contacts(hand_name: str) -> str:
    return f"{hand(hand_name)}/self_contacts"


def hand_label(hand_name: str) -> str:
    return f"{hand(hand_name)}/label"


def gains(hand_name: str) -> str:
    """One entity for all of a hand's gains: a row of F scalars per mapping (one chunk per flush, not F)."""
    return f"{GAINS}/{_part(hand_name, 'hand name')}"


def contact_force(hand_name: str) -> str:
    """One entity for all of a hand's contact forces: a row of F scalars per state."""
    return f"{CONTACT_FORCE}/{_part(hand_name, 'hand name')}"


def touching(hand_name: str) -> str:
    """One entity for whether each of a hand's tips touches anything (an object, a finger, the palm): F lanes."""
    return f"{TOUCHING}/{_part(hand_name, 'hand name')}"


def latencies(stages: tuple[str, ...], hand_name: str | None = None) -> str:
    """One entity for every stage's latency of a hand's commands (checking the stage names, which name its
    series); without a hand, one for the session."""
    for stage in stages:
        _part(stage, "latency stage")
    return LATENCY_STAGES if hand_name is None else f"{LATENCY_STAGES}/{_part(hand_name, 'hand name')}"


def latency_typical(hand_name: str | None = None) -> str:
    """p50 / p90: how fast it is (a rare spike does not move them, so their axis stays readable)."""
    return LATENCY_TYPICAL if hand_name is None else f"{LATENCY_TYPICAL}/{_part(hand_name, 'hand name')}"


def latency_worst(hand_name: str | None = None) -> str:
    """p99 / max: whether anything is late."""
    return LATENCY_WORST if hand_name is None else f"{LATENCY_WORST}/{_part(hand_name, 'hand name')}"


def rate(stream: str) -> str:
    """A stream is named by its key below the session (e.g. `th/allegro/state`): one entity part per key part."""
    parts = stream.split("/") if isinstance(stream, str) else [stream]
    return "/".join([RATES, *(_part(p, "stream name part") for p in parts)])


# --- transform frames ------------------------------------------------------------------------------------


def frame_prefix(hand_name: str) -> str:
    """Prefix of every frame of a hand, so that several hands (even two copies of one URDF) never share a frame."""
    return f"{_part(hand_name, 'hand name')}/"


def link_frame(hand_name: str, link: str) -> str:
    return f"{frame_prefix(hand_name)}{link}"


def hand_frame(hand_name: str) -> str:
    return f"{frame_prefix(hand_name)}hand_frame"
