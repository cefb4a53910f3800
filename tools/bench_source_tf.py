"""The source's cost per PH frame in process, with and without the PH's link transforms (`PHTransforms`).

    python tools/bench_source_tf.py [--rate 1000] [--frames 20000] [--rounds 3]

A frame is what the source's loop does but for the Zenoh puts: `SourceNode.tick`, the stamp and serialization an
`Outlet.put` does, and (with the transforms) `PHTransforms.build`. Rounds alternate without and with, since this
machine's speed drifts; each prints the mean and p99 per frame [µs] and the mean of a built tree alone.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from shared.nodes.source import PHTransforms, SourceConfig, SourceNode
from shared.wire.messages import Stamper


def run(rate_hz: float, frames: int, with_tf: bool) -> tuple[np.ndarray, list[int]]:
    node = SourceNode(SourceConfig(rate_hz=rate_hz))
    transforms = PHTransforms(node.hand)
    stamper = Stamper("bench")
    period_ns = round(1e9 / rate_hz)
    per_frame = np.empty(frames)
    trees = []
    for i in range(frames):
        start = time.perf_counter_ns()
        frame = node.tick()
        stamper.stamp(frame, i * period_ns)  # the stamps of frames on time, whatever this loop's speed
        frame.SerializeToString()
        if with_tf:
            tree_start = time.perf_counter_ns()
            if transforms.build(frame) is not None:
                trees.append(time.perf_counter_ns() - tree_start)
        per_frame[i] = time.perf_counter_ns() - start
    return per_frame / 1e3, trees


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rate", type=float, default=1000.0, help="PH frames a second [%(default)s]")
    parser.add_argument("--frames", type=int, default=20000, help="frames a round [%(default)s]")
    parser.add_argument("--rounds", type=int, default=3, help="rounds of each [%(default)s]")
    args = parser.parse_args()
    for _ in range(args.rounds):
        for with_tf in (False, True):
            us, trees = run(args.rate, args.frames, with_tf)
            tree = f", a tree {np.mean(trees) / 1e3:.0f} µs ({len(trees)} trees)" if trees else ""
            print(
                f"{'with' if with_tf else 'without'} ph/tf: {us.mean():.1f} µs a frame, p99 {np.percentile(us, 99):.0f}"
                f" µs{tree}"
            )


if __name__ == "__main__":
    main()
