"""The hybrid joint–Cartesian mapping (Meattini et al. 2022): library code, no transport, simulator or viewer."""

from shared.mapping.mapper import Mapper, MappingResult, MappingSession
from shared.mapping.parameters import MODES, MappingParameters, resolve_parameters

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
    from shared.hands import load_hand

    ph, th = load_hand(primary), load_hand(target)
    return Mapper(ph, th, resolve_parameters(th.config.mapping, overrides))
