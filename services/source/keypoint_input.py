"""The source with `--input`: a `KeypointNode` (shared/nodes/keypoints.py) per primary hand it drives (`--sides`),
fed by a file, a video or a camera played in real time, or by HandKeypoints from other processes (`zenoh`); its
options are in __init__.py.

Played input goes out as HandKeypoints on its PH's keypoints key (`ph/keypoints`, `ph/left/keypoints`), then its
fit as HandJoints on that PH's joints key and KeypointFit on its fit key. Each PH is fed by the person's hand of
its side (both sides: the left hand the left PH, the right the right); one PH by the `--input-side` hand (a left
hand mirrored into the right PH, or the other way). A file's frames are due at their own times; a video frame is
released at its presentation time, then tracked; a camera's frames as they come. A hand missing from a frame
(not detected, or out of view) is counted as that side's `no_hand` and its PH holds its last fit, while the
other side goes on. START plays the input from its start, STOP stops it; once it has played, the source holds
(the mapper's stale rule applies) until stopped.

`--input zenoh` subscribes to both sides' keypoint keys: a frame on a PH's key is that PH's node's (which
rejects, as `wrong_side`, a frame whose `side` is not the hand that PH is fed by); a frame for a PH this source
does not drive is counted (`undriven_keypoint_frames`) and said once.
"""

from __future__ import annotations

import argparse
import threading
import time
from collections import Counter
from collections.abc import Callable

import numpy as np

from services.source.ph_out import PHOut, published_counter
from shared.algorithms.fitting.pinch import calibrate_contact
from shared.core.errors import MessageError, ParameterError
from shared.core.sides import SIDES
from shared.models.hands import load_hand
from shared.models.human.input_sources import (
    FrameSource,
    InputSpec,
    QuietWatch,
    check_input,
    open_input,
    parse_input,
)
from shared.models.human.keypoint_files import load_hands, load_keypoints
from shared.nodes.base import Envelope
from shared.nodes.keypoints import KeypointConfig, KeypointNode, hand_frames
from shared.runtime.service import ServiceContext
from shared.wire.messages import Control, HandKeypoints
from shared.wire.transport.channels import Outlet
from shared.wire.transport.keys import ph

PLAYBACK_POLL_S = 0.1  # [s] how often an input that has played (or is paused) looks for a new play request
QUIET_POLL_S = 1.0  # [s] how often a zenoh input looks whether frames still come


def hands_by_ph(args: argparse.Namespace) -> dict[str, str]:
    """{PH side: the person's hand that drives it}, in the order left, right: each side's own hand for both
    sides; for one, `--input-side` (default: the PH's side)."""
    sides = tuple(args.sides)
    if len(sides) > 1:
        if args.input_side:
            raise ParameterError(
                f"--input-side {args.input_side} with --sides {','.join(sides)}: each of the person's hands drives "
                "the PH of its side; --input-side chooses the hand of a one-hand session"
            )
        return {side: side for side in sides}
    return {sides[0]: args.input_side or sides[0]}


def config_from(args: argparse.Namespace, spec: InputSpec, ph_side: str = "right", hand: str | None = None):
    hand = hand or args.input_side or ph_side
    return KeypointConfig(
        side=hand,
        ph_side=ph_side,
        input=spec.kind,
        filter=spec.filtered_by_default if args.filter is None else args.filter,
        min_cutoff=args.filter_min_cutoff,
        beta=args.filter_beta,
        contact_distance=contact_distance(args, hand, len(args.sides) > 1),
        paused=args.paused,
    )


def contact_distance(
    args: argparse.Namespace, hand: str | None = None, both: bool = False
) -> float | tuple[float, float, float, float]:
    """[m] `--contact-mm`, or per finger from `--pinch-calibration` (fingers it never saw pinched: `--contact-mm`):
    of a one-hand file for a one-hand session, of the `hand`'s keypoints in a two-hand file."""
    if not args.pinch_calibration:
        return args.contact_mm / 1e3
    hand = hand or args.input_side or "right"
    if both and not load_hands(args.pinch_calibration).sides:
        raise ParameterError(
            f"--pinch-calibration {args.pinch_calibration}: one hand's keypoints, and this source fits both hands: "
            "give a file with both (points (T, 2, 21, 3), sides=['left', 'right'])"
        )
    recording = load_keypoints(args.pinch_calibration, side=hand)
    per_finger = calibrate_contact(recording.points, hand, default=args.contact_mm / 1e3)
    index, middle, ring, little = per_finger  # (4,): one a finger
    return float(index), float(middle), float(ring), float(little)


class Playback:
    """Which START the input plays for (a new START restarts it), and whether the last playback finished."""

    def __init__(self, running: bool):
        self.generation = 1 if running else 0
        self.played = 0  # the generation last played
        self.done = False  # the input has played to its end at least once


class Hands:
    """The nodes of the PHs a source drives, by PH side, with their outlets: `fit(ph_side, msg, received_ns)`
    publishes what a keypoint frame gives (the PH frame first, then its fit). Not locked: the caller holds the
    lock."""

    def __init__(self, ctx: ServiceContext, configs: dict[str, KeypointConfig]):
        self.nodes = {side: KeypointNode(config, ctx.rejections, ctx.log) for side, config in configs.items()}
        self.joints = {side: PHOut(ctx, load_hand(node.primary), side) for side, node in self.nodes.items()}
        self.fits = {
            side: Outlet(ctx.session, ctx.keys.key(ph(side, "fit")), ctx.name, latest_value=False) for side in configs
        }
        self.undriven: Counter[str] = Counter()  # zenoh frames on the keys of a PH not driven, by that PH's side
        self.relabelled = 0  # tracker labels the hands' shape overrode (two-hand video)

    @property
    def running(self) -> bool:
        return all(node.running for node in self.nodes.values())

    def fit(self, ph_side: str, msg: HandKeypoints, received_ns: int) -> None:
        node = self.nodes[ph_side]
        for out in node.step([Envelope(node.keypoints_stream, msg)], received_ns):
            if out.stream == node.joints_stream:
                self.joints[ph_side].put(out.message)
            else:
                self.fits[ph_side].put(out.message)

    def on_control(self, msg: Control) -> None:
        for node in self.nodes.values():
            node.on_control(msg)

    def count(self, ctx: ServiceContext) -> None:
        """The status counters: the totals under the one-hand names; with two PHs, each side's too."""
        nodes = list(self.nodes.values())
        for side, out in self.joints.items():  # (per PH, as the glove emulator's: each side's stream its count)
            ctx.counters[published_counter(side)] = out.published
        ctx.counters["keypoint_frames"] = lambda: sum(node.frames for node in nodes)
        ctx.counters["no_hand_frames"] = lambda: sum(node.no_hand for node in nodes)
        if len(nodes) > 1:
            for side, node in self.nodes.items():
                ctx.counters[f"keypoint_frames_{side}"] = _counter(node, "frames")
                ctx.counters[f"no_hand_frames_{side}"] = _counter(node, "no_hand")
                ctx.counters[f"fitted_frames_{side}"] = _counter(node.figures, "frames")
            ctx.counters["relabelled_hands"] = lambda: self.relabelled

    def report(self) -> str:
        if len(self.nodes) == 1:
            return next(iter(self.nodes.values())).report()
        rejected = dict(next(iter(self.nodes.values())).rejections.counts) or "none"  # (one Rejections: the service's)
        per_side = "; ".join(f"{side} PH: {node.report(False)}" for side, node in self.nodes.items())
        return f"{per_side}; rejected {rejected}"


def _counter(owner: object, name: str) -> Callable[[], int]:
    return lambda: int(getattr(owner, name))


def serve_keypoints(ctx: ServiceContext, args: argparse.Namespace) -> None:
    spec = parse_input(args.input)
    check_input(spec, args.input_rate, args.hand_model)
    drive = hands_by_ph(args)
    configs = {side: config_from(args, spec, side, hand) for side, hand in drive.items()}
    for side, config in configs.items():
        ctx.log.info(
            "%s PH: the person's %s hand, contact distance %s mm%s",
            side,
            config.side,
            np.round(np.asarray(config.contact_distance) * 1e3, 1).tolist(),
            f" (index, middle, ring, little; from {args.pinch_calibration})" if args.pinch_calibration else "",
        )
    hands = Hands(ctx, configs)
    playback = Playback(hands.running)
    hands.count(ctx)
    ctx.counters["input_done"] = lambda: int(playback.done)
    lock = threading.Lock()  # frames, controls and the playback thread all drive the nodes

    def on_control(msg: Control, _received_ns: int) -> None:
        with lock:
            hands.on_control(msg)
            if msg.action == Control.START:
                playback.generation += 1

    ctx.subscribe(ctx.keys.control, Control, on_control, "control")
    c = next(iter(configs.values()))
    ctx.log.info(
        "keypoint input %s (%s, filter %s)",
        args.input,
        ", ".join(f"{hand} hand → {side} PH" for side, hand in drive.items()),
        f"on, β {c.beta:g}" if c.filter else "off",
    )
    if spec.kind == "zenoh":
        serve_zenoh(ctx, hands, lock)
        return
    source = open_input(spec, args.input_rate, args.hand_model, tuple(drive.values()))  # (loads the model first)
    keypoints = {
        side: Outlet(ctx.session, ctx.keys.key(ph(side, "keypoints")), ctx.name, latest_value=False) for side in drive
    }
    ctx.ready()
    try:
        while not ctx.stop.is_set():
            if playback.generation == playback.played or not hands.running:
                ctx.stop.wait(PLAYBACK_POLL_S)
                continue
            playback.played = playback.generation
            if play(ctx, source, playback, hands, keypoints, lock):
                playback.done = True
                ctx.log.info("input played to its end: %s", hands.report())
    finally:
        source.close()
    ctx.log.info("%s", hands.report())


def serve_zenoh(ctx: ServiceContext, hands: Hands, lock: threading.Lock) -> None:
    """Fit the HandKeypoints other processes publish, on both sides' keypoint keys, until stopped."""
    ctx.counters["undriven_keypoint_frames"] = lambda: sum(hands.undriven.values())

    def on_keypoints(ph_side: str):
        def handler(msg: HandKeypoints, received_ns: int) -> None:
            with lock:
                if ph_side in hands.nodes:
                    hands.fit(ph_side, msg, received_ns)
                    return
                key = ph(ph_side, "keypoints")
                if msg.side and msg.side != ph_side:
                    error = MessageError("wrong_side", f"keypoints of the {msg.side} hand on {key}")
                    ctx.rejections.reject(error, "keypoints")
                    return
                hands.undriven[ph_side] += 1
                if hands.undriven[ph_side] == 1:
                    driven = ", ".join(hands.nodes)
                    ctx.log.warning(
                        "HandKeypoints on %s: this source drives the %s PH (--sides %s), not fitted",
                        key,
                        driven,
                        driven,
                    )

        return handler

    for side in SIDES:
        ctx.subscribe(ctx.keys.key(ph(side, "keypoints")), HandKeypoints, on_keypoints(side), "keypoints")
    ctx.ready()
    keys = ", ".join(ctx.keys.key(ph(side, "keypoints")) for side in hands.nodes)
    ctx.log.info("waiting for HandKeypoints on %s", keys)
    quiet = QuietWatch(time.monotonic())
    while not ctx.stop.wait(QUIET_POLL_S):
        with lock:
            frames, running = sum(node.frames for node in hands.nodes.values()), hands.running
        if not running:  # paused: silence is expected, and counts from the next START
            quiet = QuietWatch(time.monotonic())
        elif (silent := quiet.update(frames, time.monotonic())) is not None:
            ctx.log.warning("no HandKeypoints on %s for %.0f s", keys, silent)
    ctx.log.info("%s", hands.report())


def play(
    ctx: ServiceContext,
    source: FrameSource,
    playback: Playback,
    hands: Hands,
    keypoints: dict[str, Outlet],
    lock: threading.Lock,
) -> bool:
    """One playback from the start; True if it reached the end (not stopped, restarted or paused). Each frame's
    hands go to their PHs' nodes: a hand the frame lacks (None) is that node's `no_hand`."""
    generation = playback.generation
    fed = {side: node.config.side for side, node in hands.nodes.items()}  # PH side -> the person's hand
    start_mono, start_wall = time.monotonic_ns(), time.time_ns()
    frames = 0
    detect_ms = 0.0
    for frame in source.frames():
        if ctx.stop.is_set() or playback.generation != generation or not hands.running:
            return False
        if source.kind == "camera":
            capture_ns = time.time_ns()  # a camera's frame is as old as its read
        else:
            wait = (start_mono + frame.t * 1e9 - time.monotonic_ns()) / 1e9
            if wait > 0 and ctx.stop.wait(wait):
                return False
            # A file's frame is taken when due; a video frame when it is released (decoded, at its time).
            capture_ns = start_wall + round(frame.t * 1e9) if source.kind == "file" else time.time_ns()
        detection = source.detect(frame)
        detect_ms += detection.detect_ms
        with lock:
            hands.relabelled += detection.relabelled
            for ph_side, msg in hand_frames(detection.hands, fed, capture_ns):
                keypoints[ph_side].put(msg)
                hands.fit(ph_side, msg, time.time_ns())
        frames += 1
    elapsed = (time.monotonic_ns() - start_mono) / 1e9
    if source.kind != "file" and frames:
        ctx.log.info(
            "%d video frames in %.1f s (%.1f fps), MediaPipe %.1f ms a frame (%.0f fps alone)",
            frames,
            elapsed,
            frames / elapsed,
            detect_ms / frames,
            1e3 * frames / detect_ms if detect_ms else 0.0,
        )
    return True
