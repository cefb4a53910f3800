"""The source with `--input`: `KeypointNode` (shared/nodes/keypoints.py) fed by a file, a video or a camera
played in real time, or by HandKeypoints from other processes (`zenoh`); its options are in __init__.py.

Played input goes out as HandKeypoints on ph/keypoints, then its fit as HandJoints on ph/joints and KeypointFit
on ph/fit. A file's frames are due at their own times; a video frame is released at its presentation time, then
tracked; a camera's frames as they come. START plays the input from its start, STOP stops it; once it has
played, the source holds (the mapper's stale rule applies) until stopped.
"""

from __future__ import annotations

import argparse
import threading
import time

import numpy as np

from services.source.ph_out import PHOut
from shared.algorithms.fitting.pinch import calibrate_contact
from shared.models.hands import load_hand
from shared.models.human.input_sources import (
    FrameSource,
    InputSpec,
    QuietWatch,
    check_input,
    open_input,
    parse_input,
)
from shared.models.human.keypoint_files import load_keypoints
from shared.nodes.base import Envelope
from shared.nodes.keypoints import PRIMARY, KeypointConfig, KeypointNode, keypoints_message
from shared.runtime.service import ServiceContext
from shared.wire.messages import Control, HandKeypoints
from shared.wire.transport.channels import Outlet
from shared.wire.transport.keys import PH_FIT, PH_JOINTS, PH_KEYPOINTS

PLAYBACK_POLL_S = 0.1  # [s] how often an input that has played (or is paused) looks for a new play request
QUIET_POLL_S = 1.0  # [s] how often a zenoh input looks whether frames still come


def config_from(args: argparse.Namespace, spec: InputSpec) -> KeypointConfig:
    return KeypointConfig(
        side=args.input_side,
        input=spec.kind,
        filter=spec.filtered_by_default if args.filter is None else args.filter,
        min_cutoff=args.filter_min_cutoff,
        beta=args.filter_beta,
        contact_distance=contact_distance(args),
        paused=args.paused,
    )


def contact_distance(args: argparse.Namespace) -> float | tuple[float, float, float, float]:
    """[m] `--contact-mm`, or per finger from `--pinch-calibration` (fingers it never saw pinched: `--contact-mm`)."""
    if not args.pinch_calibration:
        return args.contact_mm / 1e3
    recording = load_keypoints(args.pinch_calibration)
    per_finger = calibrate_contact(recording.points, args.input_side, default=args.contact_mm / 1e3)
    index, middle, ring, little = per_finger  # (4,): one a finger
    return float(index), float(middle), float(ring), float(little)


class Playback:
    """Which START the input plays for (a new START restarts it), and whether the last playback finished."""

    def __init__(self, running: bool):
        self.generation = 1 if running else 0
        self.played = 0  # the generation last played
        self.done = False  # the input has played to its end at least once


def serve_keypoints(ctx: ServiceContext, args: argparse.Namespace) -> None:
    spec = parse_input(args.input)
    check_input(spec, args.input_rate, args.hand_model)
    config = config_from(args, spec)
    ctx.log.info(
        "contact distance %s mm%s",
        np.round(np.asarray(config.contact_distance) * 1e3, 1).tolist(),
        f" (index, middle, ring, little; from {args.pinch_calibration})" if args.pinch_calibration else "",
    )
    node = KeypointNode(config, ctx.rejections, ctx.log)
    joints = PHOut(ctx, load_hand(PRIMARY))  # the fitted frames, and the PH's link transforms
    fits = Outlet(ctx.session, ctx.keys.ph_fit, ctx.name, latest_value=False)
    playback = Playback(node.running)
    ctx.counters["frames_published"] = lambda: joints.stamper.seq
    ctx.counters["keypoint_frames"] = lambda: node.frames
    ctx.counters["no_hand_frames"] = lambda: node.no_hand
    ctx.counters["input_done"] = lambda: int(playback.done)
    lock = threading.Lock()  # frames, controls and the playback thread all drive the node

    outlets: dict[str, PHOut | Outlet] = {PH_JOINTS: joints, PH_FIT: fits}

    def fit(msg: HandKeypoints, received_ns: int) -> None:
        with lock:
            for out in node.step([Envelope(PH_KEYPOINTS, msg)], received_ns):  # the PH frame first, then its fit
                outlets[out.stream].put(out.message)

    def on_control(msg: Control, _received_ns: int) -> None:
        with lock:
            node.on_control(msg)
            if msg.action == Control.START:
                playback.generation += 1

    ctx.subscribe(ctx.keys.control, Control, on_control, "control")
    c = node.config
    ctx.log.info(
        "keypoint input %s (%s hand, filter %s)", args.input, c.side, f"on, β {c.beta:g}" if c.filter else "off"
    )
    if spec.kind == "zenoh":
        ctx.subscribe(ctx.keys.ph_keypoints, HandKeypoints, fit, "keypoints")
        ctx.ready()
        ctx.log.info("waiting for HandKeypoints on %s", ctx.keys.ph_keypoints)
        quiet = QuietWatch(time.monotonic())
        while not ctx.stop.wait(QUIET_POLL_S):
            with lock:
                frames, running = node.frames, node.running
            if not running:  # paused: silence is expected, and counts from the next START
                quiet = QuietWatch(time.monotonic())
            elif (silent := quiet.update(frames, time.monotonic())) is not None:
                ctx.log.warning("no HandKeypoints on %s for %.0f s", ctx.keys.ph_keypoints, silent)
        ctx.log.info("%s", node.report())
        return
    source = open_input(spec, args.input_rate, args.hand_model)  # (the model loads before the service is ready)
    keypoints = Outlet(ctx.session, ctx.keys.ph_keypoints, ctx.name, latest_value=False)
    ctx.ready()
    try:
        while not ctx.stop.is_set():
            if playback.generation == playback.played or not node.running:
                ctx.stop.wait(PLAYBACK_POLL_S)
                continue
            playback.played = playback.generation
            if play(ctx, source, playback, node, keypoints, fit):
                playback.done = True
                ctx.log.info("input played to its end: %s", node.report())
    finally:
        source.close()
    ctx.log.info("%s", node.report())


def play(ctx, source: FrameSource, playback: Playback, node: KeypointNode, keypoints: Outlet, fit) -> bool:
    """One playback from the start; True if it reached the end (not stopped, restarted or paused)."""
    generation, side = playback.generation, node.config.side
    start_mono, start_wall = time.monotonic_ns(), time.time_ns()
    frames = 0
    detect_ms = 0.0
    for frame in source.frames():
        if ctx.stop.is_set() or playback.generation != generation or not node.running:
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
        msg = keypoints_message(detection.points, side, capture_ns)
        keypoints.put(msg)
        fit(msg, time.time_ns())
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
