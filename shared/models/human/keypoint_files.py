"""Keypoint recordings on disk: `.npy` arrays (T, 21, 3) [m] and `.npz` archives holding one, with their rate.

An `.npz` holds the array under `world_landmarks_m` (what handmap's MediaPipe extraction writes) or
`keypoints`, and optionally `fps` [Hz] or `timestamps` (T,) [s] and a `detected` (T,) bool mask (frames without
a hand). A rate given by the caller is used when the file has none, and overrides `fps` (never `timestamps`).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from shared.core.errors import HandmapError

ARRAY_KEYS = ("world_landmarks_m", "keypoints")


class KeypointFileError(HandmapError, ValueError):
    """A keypoint file that is missing, unreadable or holds no usable (T, 21, 3) array."""


class KeypointRecording(NamedTuple):
    points: np.ndarray  # (T, 21, 3) [m] float
    times: np.ndarray  # (T,) [s] from 0, increasing
    rate_hz: float  # [Hz] nominal frame rate
    detected: np.ndarray  # (T,) bool: frames that hold a hand
    source: str  # the file's path


def load_keypoints(path: str | Path, rate_hz: float | None = None) -> KeypointRecording:
    """Read a `.npy` or `.npz` keypoint file; `rate_hz` [Hz] when the file has no `fps` or `timestamps`."""
    path = Path(path)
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
            arrays = {"keypoints": np.load(path, allow_pickle=False)}
        elif suffix == ".npz":
            with np.load(path, allow_pickle=False) as z:
                arrays = {k: z[k] for k in z.files}
        else:
            raise KeypointFileError(f"{path}: expected a .npy or .npz keypoint file")
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise KeypointFileError(f"{path}: not a readable numpy file ({exc})") from None
    key = next((k for k in ARRAY_KEYS if k in arrays), None)
    if key is None:
        raise KeypointFileError(
            f"{path}: holds {sorted(arrays)}, expected an array named one of {', '.join(ARRAY_KEYS)}"
        )
    points = arrays[key]
    if points.ndim != 3 or points.shape[1:] != (21, 3) or points.shape[0] < 1:
        raise KeypointFileError(f"{path}: {key} has shape {points.shape}, expected (T, 21, 3) [m] with T ≥ 1")
    if not np.issubdtype(points.dtype, np.number):
        raise KeypointFileError(f"{path}: {key} has dtype {points.dtype}, expected numbers [m]")
    n = points.shape[0]
    detected = np.ones(n, dtype=bool)
    if "detected" in arrays:
        detected = np.asarray(arrays["detected"]).astype(bool)
        if detected.shape != (n,):
            raise KeypointFileError(f"{path}: detected has shape {detected.shape}, expected ({n},)")
    if "timestamps" in arrays:
        times = np.asarray(arrays["timestamps"], dtype=float)
        if times.shape != (n,) or not np.isfinite(times).all() or (n > 1 and not (np.diff(times) > 0).all()):
            raise KeypointFileError(f"{path}: timestamps must be ({n},) finite and increasing [s]")
        times = times - times[0]
        rate = float((n - 1) / times[-1]) if n > 1 else float(rate_hz or 30.0)
        return KeypointRecording(points.astype(float), times, rate, detected, str(path))
    if rate_hz is None and "fps" in arrays:
        rate_hz = float(np.asarray(arrays["fps"]).reshape(()))
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise KeypointFileError(f"{path}: fps {rate_hz}: expected > 0")
    if rate_hz is None:
        raise KeypointFileError(f"{path}: the file has no fps or timestamps; give the input rate (--input-rate HZ)")
    return KeypointRecording(points.astype(float), np.arange(n) / rate_hz, float(rate_hz), detected, str(path))
