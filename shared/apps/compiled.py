"""The per-frame kernels compiled ahead of the processes that use them.

Numba compiles a kernel the first time it is called and keeps the machine code in its cache (beside the sources,
or `NUMBA_CACHE_DIR`): after a fresh install or an edit of a kernel that first compile takes 30-60 s on a
2-core machine, every later process loads the cache in well under a second. A graph starts its mappers in
parallel and an evaluation its workers: compiled there, each would compile the same kernels at once, and a source
that fits keypoints would sit silent for half a minute before its first frame. `prepare` compiles them once, in
the process that starts the others, before it does. It lives with the applications because it warms kernels of
two sibling packages (mapping and fitting).
"""

from __future__ import annotations

import logging
import sys
import threading
import time

COMPILE_NOTICE_S = 5.0  # [s] a prepare that took longer than this compiled (a cache load takes ~1 s)


def prepare(say: bool = True, fitting: bool = False) -> float | None:
    """Compile (or load) every per-frame kernel of the mapper's frames, and with `fitting` the keypoint fit's and
    its pinch stage's; the seconds it took if it compiled, else None. With `say`, a compile that outlasts
    `COMPILE_NOTICE_S` is announced on stderr: the wait would otherwise look like a hang."""
    from shared.algorithms.fitting.fit import KeypointFitter
    from shared.algorithms.mapping.mapper import Mapper
    from shared.algorithms.mapping.parameters import resolve_parameters
    from shared.models.hands import load_hand

    started = time.perf_counter()
    notice = threading.Timer(COMPILE_NOTICE_S, _announce)
    notice.daemon = True
    if say:
        notice.start()
    # The warm-up's hand is no session's: what its collision model warns of (a pair touching at the zero pose)
    # would only puzzle a user who runs another hand.
    collision_log = logging.getLogger("shared.models.hands.collision")
    level = collision_log.level
    collision_log.setLevel(logging.ERROR)
    try:
        target = load_hand("three_finger")
        # Workspace mode: its warm-up compiles the workspace gains, the distance gains and the IK path.
        Mapper(load_hand("paradigmatic"), target, resolve_parameters(target.config.mapping, {"mode": "workspace"}))
        if fitting:
            KeypointFitter()  # (its constructor compiles or loads the fit and the pinch stage)
    finally:
        notice.cancel()
        collision_log.setLevel(level)
    took = time.perf_counter() - started
    return took if took > COMPILE_NOTICE_S else None


def _announce() -> None:
    print(
        "handmap: compiling the per-frame kernels (once after an install or an edit of them: 30-60 s)",
        file=sys.stderr,
        flush=True,
    )
