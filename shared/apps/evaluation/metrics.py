"""The seed paper's Figure 6 metrics over lock-step traces, on the definitions of `shared.algorithms.figures.quality`.

Per TH finger other than the thumb (the thumb–finger pair is what both errors describe):
- joint_error_cartesian_phase [rad]: mean over the frames where the finger's gain k = 1 of
  ‖q_TH,finger − JointMap(q_PH)_finger‖₂ (tip-to-tip experiment);
- cartesian_error_joint_phase [-]: mean over the frames where k = 0 of
  ‖(p_TH,f − p_TH,T) − c_s (p_PH,f − p_PH,T)‖₂ / d_open (tip-to-tip experiment);
- sphere_cartesian_error [-]: that Cartesian error at the sphere grasp (the last frame, the closed PH held
  `settle` seconds), every non-thumb finger;
- cylinder_joint_error [rad]: that joint error at the cylinder grasp (the last frame, the end of the pinch's
  hold), the index — the finger that pinches.
The grasp metrics exist only where the grasp happened (`grasped`: the thumb and every finger the grasp needs —
sphere: all of them, cylinder: the index — touch the object at the last frame); elsewhere they are null, with the
reason in `note`.
A metric's value is the mean of its per-finger values over the fingers that have frames (each finger counts once,
however long its window). The windows of the hybrids are their own gains; the baselines have none (joint k ≡ 0,
cartesian k ≡ 1), so theirs are the frames where the distance-based gain of the same PH frame is 1 or 0.

`value` is computed from the mapper's command (what the mapping asks for: the joint baseline's joint error is 0 by
construction); `value_sim` from the simulated joints after the frame's physics (what the robot reached).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from shared.algorithms.figures.quality import Quality
from shared.apps.evaluation.runner import Trace
from shared.models.human.motions import PH_TOUCH

PHASE_METRICS = ("joint_error_cartesian_phase", "cartesian_error_joint_phase")
GRASP_METRICS = {"sphere": "sphere_cartesian_error", "cylinder": "cylinder_joint_error"}
METRICS = (*PHASE_METRICS, *GRASP_METRICS.values())
UNITS = {
    "joint_error_cartesian_phase": "rad",
    "cartesian_error_joint_phase": "-",
    "sphere_cartesian_error": "-",
    "cylinder_joint_error": "rad",
}
HYBRIDS = ("distance", "workspace")
CYLINDER_FINGERS = ("index",)


def frame_errors(quality: Quality, q_primary: np.ndarray, q_target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(joint errors (N, F−1) [rad], Cartesian errors (N, F−1) [-]) of every frame, columns `quality.fingers`."""
    joint = np.array([quality.joint_errors(a, b) for a, b in zip(q_primary, q_target)])
    cart = np.array([quality.cartesian_errors(a, b) for a, b in zip(q_primary, q_target)])
    return joint, cart


def window_gains(trace: Trace) -> tuple[np.ndarray, str]:
    """The gains whose 1 / 0 frames make the phase windows, and how they were obtained."""
    if trace.mapping in HYBRIDS:
        return trace.k, "own gains"
    return trace.k_reference, "distance-based gains of the same PH frame (the baseline has no gain of its own)"


def _mean(values: dict[str, float | None]) -> float | None:
    present = [v for v in values.values() if v is not None]
    return float(np.mean(present)) if present else None


def _entry(trace: Trace, metric: str, per_finger: dict, per_finger_sim: dict | None, **extra: Any) -> dict:
    entry = {
        "hand": trace.hand,
        "mapping": trace.mapping,
        "experiment": trace.experiment,
        "metric": metric,
        "unit": UNITS[metric],
        "value": _mean(per_finger),
        "per_finger": per_finger,
        "value_sim": None if per_finger_sim is None else _mean(per_finger_sim),
        "per_finger_sim": per_finger_sim,
        **extra,
    }
    missing = [f for f, v in per_finger.items() if v is None]
    if missing:
        entry["note"] = f"no frame in the window for {', '.join(missing)}" + (
            " (so no value at all)" if entry["value"] is None else " (left out of the mean)"
        )
    return entry


def phase_metrics(trace: Trace, quality: Quality) -> list[dict]:
    """The two tip-to-tip metrics of one trace."""
    gains, window = window_gains(trace)
    rows = [trace.fingers.index(f) for f in quality.fingers]
    sources = {"command": trace.q_command, "sim": trace.q_sim}
    errors = {name: frame_errors(quality, trace.q_primary, q) for name, q in sources.items() if q is not None}
    out = []
    for metric, column, level in (("joint_error_cartesian_phase", 0, 1.0), ("cartesian_error_joint_phase", 1, 0.0)):
        masks = {f: gains[:, r] == level for f, r in zip(quality.fingers, rows)}
        per = {}
        for name, errs in errors.items():
            per[name] = {
                f: (float(errs[column][masks[f], j].mean()) if masks[f].any() else None)
                for j, f in enumerate(quality.fingers)
            }
        frames = {f: int(m.sum()) for f, m in masks.items()}
        out.append(_entry(trace, metric, per["command"], per.get("sim"), frames=frames, window=window))
    return out


def grasp_metric(trace: Trace, quality: Quality) -> dict:
    """The grasp metric of a sphere or cylinder trace, at its last frame."""
    metric = GRASP_METRICS[trace.experiment]
    fingers = quality.fingers if trace.experiment == "sphere" else [f for f in CYLINDER_FINGERS if f in quality.fingers]
    cols = [quality.fingers.index(f) for f in fingers]
    which = 1 if trace.experiment == "sphere" else 0

    def at_grasp(q_target: np.ndarray) -> dict[str, float | None]:  # (None below: no grasp)
        errs = (quality.joint_errors, quality.cartesian_errors)[which](trace.q_primary[-1], q_target[-1])
        return {f: float(errs[c]) for f, c in zip(fingers, cols)}

    obj = trace.obj
    grasped = bool(trace.grasped)
    per, per_sim = at_grasp(trace.q_command), None if trace.q_sim is None else at_grasp(trace.q_sim)
    missing = [f for f in trace.grasp_fingers if f not in trace.final_contacts]
    if not grasped:
        per = dict.fromkeys(per, None)
        per_sim = None if per_sim is None else dict.fromkeys(per_sim, None)
    entry = _entry(
        trace,
        metric,
        per,
        per_sim,
        frames=dict.fromkeys(fingers, 1 if grasped else 0),
        window=f"the grasp: the last frame, t = {trace.t[-1]:.2f} s",
        contact_time_s={f: round(t, 4) for f, t in sorted(trace.contact_time.items())},
        contact_gain={f: round(k, 4) for f, k in sorted(trace.contact_gain.items())},
        held=list(trace.held),
        final_contacts=list(trace.final_contacts),
        touching=list(trace.final_contacts),
        grasp_fingers=list(trace.grasp_fingers),
        grasped=grasped,
        enforced_mapping=trace.enforced,
        object=None
        if obj is None
        else {"shape": obj.shape, "position_m": list(obj.position), "radius_m": obj.radius, "length_m": obj.length},
    )
    if not grasped:
        entry["note"] = (
            f"no grasp: {', '.join(missing)} not touching the {obj.shape if obj else 'object'} at the last frame "
            f"(touching: {', '.join(trace.final_contacts) or 'nothing'}), so no value at the grasp"
        )
    return entry


def tip_contacts(trace: Trace, quality: Quality) -> list[dict]:
    """Tip-to-tip: how close the TH thumb and finger tips come while the PH tips touch [mm], per finger."""
    primary, target = quality.primary, quality.target
    ph_thumb, th_thumb = primary.fingers.index("thumb"), target.fingers.index("thumb")
    out = []
    ph_tips = np.array([primary.tip_positions(q) for q in trace.q_primary])
    th_cmd = np.array([target.tip_positions(q) for q in trace.q_command])
    th_sim = None if trace.q_sim is None else np.array([target.tip_positions(q) for q in trace.q_sim])
    for f in quality.fingers:
        src = primary.fingers.index(target.config.finger(f).source)
        row = target.fingers.index(f)
        touch = np.linalg.norm(ph_tips[:, src] - ph_tips[:, ph_thumb], axis=1) < PH_TOUCH
        entry: dict[str, Any] = {"hand": trace.hand, "mapping": trace.mapping, "finger": f, "frames": int(touch.sum())}
        for name, tips in (("command", th_cmd), ("sim", th_sim)):
            if tips is None or not touch.any():
                entry[f"gap_{name}_mm_min"] = entry[f"gap_{name}_mm_mean"] = entry[f"gap_{name}_mm_max"] = None
                continue
            gap = np.linalg.norm(tips[touch, row] - tips[touch, th_thumb], axis=1) * 1e3
            entry[f"gap_{name}_mm_min"] = float(gap.min())
            entry[f"gap_{name}_mm_mean"] = float(gap.mean())
            entry[f"gap_{name}_mm_max"] = float(gap.max())
        out.append(entry)
    return out


def trace_metrics(trace: Trace, quality: Quality) -> list[dict]:
    if trace.experiment == "tip_to_tip":
        return phase_metrics(trace, quality)
    return [grasp_metric(trace, quality)]
