"""SynGrasp-convention forward kinematics of the reference DH tables, written independently of the URDFs.

Row layout [alpha, a, theta, d]; A_i = Rz(theta0_i + q_i) Tz(d_i) Tx(a_i) Rx(alpha_i); fingertip = origin of the
last DH frame, base matrices as tabulated (reflections included: SynGrasp multiplies them as they are).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data"


def reference() -> dict:
    return json.loads((DATA / "hand_kinematics_reference.json").read_text())


def reference_map() -> dict:
    raw = json.loads((DATA / "dh_reference_map.json").read_text())
    return {k: v for k, v in raw.items() if not k.startswith("_")}


def _dh(alpha: float, a: float, theta: float, d: float) -> np.ndarray:
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])


def tip_mm(finger: dict, q: np.ndarray) -> np.ndarray:
    """Fingertip [mm] in the SynGrasp palm frame for joint angles q [rad] measured from theta0."""
    t = np.eye(4)
    t[:3, :3] = np.array(finger["base"]["matrix"], dtype=float)
    t[:3, 3] = finger["base"]["xyz_mm"]
    for row, qi in zip(finger["dh"], q, strict=True):
        t = t @ _dh(row["alpha"], row["a"], row["theta0"] + qi, row["d"])
    return t[:3, 3]


def rigid_fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation R and translation t minimising |R src + t - dst| (Kabsch), for (N, 3) point sets."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    sign = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, sign]) @ u.T
    return r, cd - r @ cs
