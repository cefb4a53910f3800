"""One BLAS thread per process: handmap's matrices are at most a few tens of rows.

At those sizes a BLAS thread pool costs more in hand-offs between threads than it saves, and on a small machine
its spinning threads take cores from the other services of the graph: the mapper's IK frames were 40 % slower
with OpenBLAS's default pool on 2 cores. numpy and scipy each load their own OpenBLAS; threadpoolctl limits every
BLAS library loaded so far, so this runs after the numerical modules are imported.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def use_one_blas_thread() -> None:
    threadpool_limits(limits=1, user_api="blas")
