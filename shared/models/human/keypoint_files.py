"""Keypoint recordings on disk: one hand's `.npy` array (T, 21, 3) [m], or an `.npz` archive of one hand or both.

An `.npz` holds the points under `world_landmarks_m` (what handmap's MediaPipe extraction writes) or
`keypoints`, and optionally `fps` [Hz] or `timestamps` (T,) [s] and a `detected` bool mask of the frames that
hold the hand. A rate given by the caller is used when the file has none, and overrides `fps` (never
`timestamps`).

Both hands in one file: the points (T, H, 21, 3) with H = 1 or 2 and `sides` (H,), the person's hand of each
("left", "right", each once), `detected` then (T, H). Written by hand:

    np.savez("both.npz", keypoints=np.stack([left, right], axis=1), sides=["left", "right"], fps=30.0)

A frame one hand is missing from is `detected` False for that hand (its points are not read). `load_hands` reads
either kind; `load_keypoints` one hand (of a two-hand file, the `side` asked for).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from shared.core.errors import HandmapError
from shared.core.sides import SIDES

ARRAY_KEYS = ("world_landmarks_m", "keypoints")


class KeypointFileError(HandmapError, ValueError):
    """A keypoint file that is missing, unreadable or holds no usable (T, 21, 3) array."""


class KeypointRecording(NamedTuple):
    points: np.ndarray  # (T, 21, 3) [m] float
    times: np.ndarray  # (T,) [s] from 0, increasing
    rate_hz: float  # [Hz] nominal frame rate
    detected: np.ndarray  # (T,) bool: frames that hold a hand
    source: str  # the file's path


class HandsRecording(NamedTuple):
    """The hands of a keypoint file: `sides` names each (the person's hand), () for a one-hand file whose side
    the file does not say (the caller's)."""

    points: np.ndarray  # (T, H, 21, 3) [m] float
    times: np.ndarray  # (T,) [s] from 0, increasing
    rate_hz: float  # [Hz] nominal frame rate
    detected: np.ndarray  # (T, H) bool: frames that hold each hand
    sides: tuple[str, ...]  # (H,) "left" | "right", or () for one unnamed hand
    source: str  # the file's path

    def hand(self, index: int) -> KeypointRecording:
        """One hand of the file, by its index along H."""
        return KeypointRecording(self.points[:, index], self.times, self.rate_hz, self.detected[:, index], self.source)


def load_keypoints(path: str | Path, rate_hz: float | None = None, side: str | None = None) -> KeypointRecording:
    """One hand of a `.npy` or `.npz` keypoint file; `rate_hz` [Hz] when the file has no `fps` or `timestamps`.

    `side`: the hand to take of a file with both ("left" or "right"); a one-hand file's hand whatever `side` is
    (the file does not say which it is, or says `side`)."""
    hands = load_hands(path, rate_hz)
    if not hands.sides:
        return hands.hand(0)
    if side is None and len(hands.sides) == 1:
        return hands.hand(0)
    if side not in hands.sides:
        asked = "no side was given" if side is None else f"not the {side} hand"
        raise KeypointFileError(f"{path}: holds the hands {', '.join(hands.sides)} (sides), {asked}")
    return hands.hand(hands.sides.index(side))


def load_hands(path: str | Path, rate_hz: float | None = None) -> HandsRecording:
    """Every hand of a `.npy` or `.npz` keypoint file (one unnamed hand, or up to two named by `sides`)."""
    path = Path(path)
    arrays = _read_arrays(path, rate_hz)
    key = next((k for k in ARRAY_KEYS if k in arrays), None)
    if key is None:
        raise KeypointFileError(
            f"{path}: holds {sorted(arrays)}, expected an array named one of {', '.join(ARRAY_KEYS)}"
        )
    points = arrays[key]
    sides = _sides(path, arrays, points.ndim)
    shape = (len(sides), 21, 3) if sides else (21, 3)
    if points.ndim != len(shape) + 1 or points.shape[1:] != shape or points.shape[0] < 1:
        expected = f"(T, {len(sides)}, 21, 3) [m] for sides {list(sides)}" if sides else "(T, 21, 3) [m]"
        hint = "" if sides or points.ndim != 4 else " (both hands: (T, 2, 21, 3) with sides=['left', 'right'])"
        raise KeypointFileError(f"{path}: {key} has shape {points.shape}, expected {expected} with T ≥ 1{hint}")
    if not np.issubdtype(points.dtype, np.number):
        raise KeypointFileError(f"{path}: {key} has dtype {points.dtype}, expected numbers [m]")
    n, h = points.shape[0], max(len(sides), 1)
    detected = np.ones((n, h), dtype=bool)
    if "detected" in arrays:
        mask = np.asarray(arrays["detected"]).astype(bool)
        if mask.shape != ((n, h) if sides else (n,)):
            want = f"({n}, {h})" if sides else f"({n},)"
            raise KeypointFileError(f"{path}: detected has shape {mask.shape}, expected {want}")
        detected = mask.reshape(n, h)
    times, rate = _times(path, arrays, n, rate_hz)
    return HandsRecording(points.astype(float).reshape(n, h, 21, 3), times, rate, detected, sides, str(path))


def _read_arrays(path: Path, rate_hz: float | None) -> dict[str, np.ndarray]:
    if rate_hz is not None and not (np.isfinite(rate_hz) and rate_hz > 0):
        raise KeypointFileError(f"{path}: input rate {rate_hz} Hz: expected > 0")
    if not path.is_file():
        raise KeypointFileError(f"{path}: no such keypoint file")
    suffix = path.suffix.lower()
    magic = {".npy": (b"\x93NUMPY", "a .npy array"), ".npz": (b"PK", "a .npz archive (a zip file)")}.get(suffix)
    if magic is not None:
        with path.open("rb") as f:
            if f.read(len(magic[0])) != magic[0]:
                raise KeypointFileError(f"{path}: not {magic[1]}: its first bytes are not numpy's")
    try:
        if suffix == ".npy":
            return {"keypoints": np.load(path, allow_pickle=False)}
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                return {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise KeypointFileError(f"{path}: not a readable numpy file ({exc})") from None
    raise KeypointFileError(f"{path}: expected a .npy or .npz keypoint file")


def _sides(path: Path, arrays: dict[str, np.ndarray], ndim: int) -> tuple[str, ...]:
    """The `sides` of a file that names its hands, () for a one-hand file without it."""
    if "sides" not in arrays:
        return ()
    raw = np.asarray(arrays["sides"])
    sides = tuple(str(s) for s in raw.ravel().tolist())
    if raw.ndim != 1 or not 1 <= len(sides) <= 2 or not set(sides) <= set(SIDES) or len(set(sides)) != len(sides):
        raise KeypointFileError(
            f"{path}: sides {sides!r}: expected one or two distinct of {', '.join(SIDES)}, one per hand, e.g. "
            "sides=['left', 'right'] for points (T, 2, 21, 3)"
        )
    return sides


def _times(path: Path, arrays: dict[str, np.ndarray], n: int, rate_hz: float | None) -> tuple[np.ndarray, float]:
    """(T,) frame times [s] from 0 and the nominal rate [Hz]: `timestamps`, else the rate given, else `fps`."""
    if "timestamps" in arrays:
        times = np.asarray(arrays["timestamps"], dtype=float)
        if times.shape != (n,) or not np.isfinite(times).all() or (n > 1 and not (np.diff(times) > 0).all()):
            raise KeypointFileError(f"{path}: timestamps must be ({n},) finite and increasing [s]")
        times = times - times[0]
        return times, float((n - 1) / times[-1]) if n > 1 else float(rate_hz or 30.0)
    if rate_hz is None and "fps" in arrays:
        rate_hz = float(np.asarray(arrays["fps"]).reshape(()))
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise KeypointFileError(f"{path}: fps {rate_hz}: expected > 0")
    if rate_hz is None:
        raise KeypointFileError(f"{path}: the file has no fps or timestamps; give the input rate (--input-rate HZ)")
    return np.arange(n) / rate_hz, float(rate_hz)
