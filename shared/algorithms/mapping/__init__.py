"""The hybrid joint–Cartesian mapping (Meattini et al. 2022): library code, no transport, simulator or viewer."""

from __future__ import annotations

from typing import TYPE_CHECKING

from shared.algorithms.mapping.parameters import MODES, MappingParameters, resolve_parameters

if TYPE_CHECKING:
    from shared.algorithms.mapping.mapper import Mapper, MappingResult, MappingSession

_LAZY = ("Mapper", "MappingResult", "MappingSession")


def __getattr__(name: str):
    # The mapper pulls in Pinocchio and SciPy (~0.4 s): only what maps pays for it, not every CLI start.
    if name in _LAZY:
        from shared.algorithms.mapping import mapper

        return getattr(mapper, name)
    raise AttributeError(f"module 'shared.algorithms.mapping' has no attribute {name!r}")


__all__ = [
    "MODES",
    "Mapper",
    "MappingParameters",
    "MappingResult",
    "MappingSession",
    "build_mapper",
    "resolve_parameters",
]


def build_mapper(primary: str, target: str, overrides: dict | None = None) -> Mapper:
    """A mapper between two hands given by name or path, with the target hand's default parameters overridden."""
    from shared.algorithms.mapping.mapper import Mapper
    from shared.models.hands import load_hand

    ph, th = load_hand(primary), load_hand(target)
    return Mapper(ph, th, resolve_parameters(th.config.mapping, overrides))
