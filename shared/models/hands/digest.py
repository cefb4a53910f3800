"""The identity of hand models for caches: results that depend only on hands are named by these bytes' hash."""

from __future__ import annotations

import hashlib

from shared.models.hands.kinematics import HandKinematics


def model_digest(hands: tuple[HandKinematics, ...], extra: bytes = b"") -> hashlib._Hash:
    """A sha256 over the hands' URDF and hand.toml bytes and `extra`; callers add their own fields."""
    digest = hashlib.sha256()
    for hand in hands:
        digest.update(hand.config.urdf.read_bytes())
        digest.update((hand.config.folder / "hand.toml").read_bytes())
    digest.update(extra)
    return digest
