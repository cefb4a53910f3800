"""The numeric stack a session was mapped on: the packages whose floating-point results a command depends on.

A replay reproduces the live commands bit for bit on the same stack. Another numpy, scipy or Pinocchio build can
round differently in the last bits (seen: 4.9e-14 rad on 91 of 397 frames after a numpy/Pinocchio upgrade), so
`replay --verify` compares against the versions a recording names.
"""

from __future__ import annotations

from importlib import metadata

NUMERIC_STACK = ("numpy", "scipy", "pin", "pybullet")


def versions(names: tuple[str, ...] = NUMERIC_STACK) -> dict[str, str | None]:
    out: dict[str, str | None] = {}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out
