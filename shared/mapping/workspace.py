"""Workspace-based Cartesian mapping (eqs. 19-20) and transition (eqs. 21-22), per thumb–finger pair.

Everything here depends only on the two hands and the parameters, so it is built once (`build_workspaces`) and
cached (`load_or_build`); per frame, `WorkspaceCartesian` does a translation, a scale and a table look-up.

Choices (documented in docs of the mapper):
- The G frames have the hand frame's orientation permuted so that x is normal to the finger's frontal plane (the
  palm normal), y normal to its sagittal plane (the knuckle row) and z along the finger. Both G frames share this
  orientation relative to their hand frames, so T_THG · T_PHG⁻¹ is the translation g_TH − g_PH.
- b makes the TH hull's extent along G-x (either side of g) fit inside the relocated PH hull scaled by b.
- f is a radial-basis-function interpolant (values 1 on and inside H, 0 on and outside H_s) tabulated on a
  regular grid of step `voxel`; grid nodes inside H are set to 1 and nodes outside H_s to 0, and f is read by
  trilinear interpolation: continuous everywhere, O(1) per frame whatever the number of workspace points.
"""

from __future__ import annotations

import io
import json
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.cache import cache_dir, model_digest, write_atomically
from shared.hands import HandKinematics
from shared.mapping.gains import workspace_gain
from shared.mapping.parameters import MappingParameters

log = logging.getLogger(__name__)

FORMAT_VERSION = 2  # bump when what is cached, or how it is computed, changes
SAMPLE_BUDGET_JOINTS = 4  # a finger gets about samples_per_joint ** 4 samples, whatever its number of joints
G_AXIS = 2  # G-x (normal to the finger's frontal plane) is the hand frame's z, the palm normal


@dataclass(frozen=True)
class Hull:
    """A convex hull of voxel corners, in the hand frame [m]."""

    equations: np.ndarray  # (m, 4): n · p + c <= 0 inside, |n| = 1
    vertices: np.ndarray  # (v, 3)
    centroid: np.ndarray  # (3,) volumetric centroid
    volume: float  # [m^3]

    def gauge(self, p: np.ndarray) -> np.ndarray:
        """ρ(p) >= 0 with ρ <= 1 inside H and ρ <= s inside H scaled by s about the centroid; p is (..., 3)."""
        n, c = self.equations[:, :3], self.equations[:, 3]
        heights = -(n @ self.centroid + c)  # distance of the centroid to each facet, > 0
        return np.max(((p - self.centroid) @ n.T) / heights, axis=-1)


@dataclass(frozen=True)
class PairWorkspace:
    """One thumb–finger pair's precomputed data. Positions in each hand's own hand frame [m]."""

    finger: str  # TH finger name
    source: str  # PH finger it follows
    ph_hull: Hull
    th_hull: Hull | None  # None: the TH thumb and finger workspaces do not meet (at this voxel size)
    th_centroid: np.ndarray  # (3,) TH g (where the TH workspaces come closest, when they do not meet)
    b: float  # scale about TH g (eq. 20)
    grid_origin: np.ndarray  # (3,) position of grid node (0, 0, 0)
    grid_step: float
    grid: np.ndarray  # (nx, ny, nz) f at the nodes, in [0, 1]
    ph_voxels: int = 0  # voxels both PH fingertips reach (B_PHH)
    th_voxels: int = 0  # voxels both TH fingertips reach (B_THH); 0 where they do not meet


@dataclass(frozen=True)
class Workspaces:
    pairs: tuple[PairWorkspace, ...]  # one per TH finger other than the thumb, in TH finger order
    key: str
    build_seconds: float


def finger_samples(hand: HandKinematics, finger: str, per_joint: int) -> np.ndarray:
    """(N, 3) fingertip positions over a joint-space grid of the finger's actuated joints, others at neutral."""
    idx = hand.finger_joint_index[finger]
    n = max(2, round(per_joint ** (SAMPLE_BUDGET_JOINTS / len(idx))))
    axes = [np.linspace(hand.lower[i], hand.upper[i], n) for i in idx]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(idx))
    row = hand.fingers.index(finger)
    q = hand.neutral().copy()
    out = np.empty((len(grid), 3))
    for k, values in enumerate(grid):
        q[idx] = values
        out[k] = hand.tip_positions(q)[row]
    return out


def _voxels(points: np.ndarray, voxel: float) -> set[tuple[int, int, int]]:
    return set(map(tuple, np.floor(points / voxel).astype(np.int64).tolist()))


def _hull(cells: set[tuple[int, int, int]], voxel: float) -> Hull:
    corners = (
        np.array(
            [(i + dx, j + dy, k + dz) for i, j, k in cells for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)],
            dtype=float,
        )
        * voxel
    )
    corners = np.unique(corners, axis=0)
    from scipy.spatial import ConvexHull  # build time only: a service that loads cached workspaces skips 0.1 s

    hull = ConvexHull(corners)
    eq = hull.equations
    verts = corners[hull.vertices]
    inner = verts.mean(axis=0)
    vol, moment = 0.0, np.zeros(3)
    for simplex in hull.simplices:
        a, b, c = corners[simplex]
        v = abs(np.dot(a - inner, np.cross(b - inner, c - inner))) / 6.0
        vol += v
        moment += v * (inner + a + b + c) / 4.0
    return Hull(eq, verts, moment / vol, float(hull.volume))


def _intersection(hand: HandKinematics, finger: str, thumb_tips: np.ndarray, per_joint: int, voxel: float):
    tips = finger_samples(hand, finger, per_joint)
    common = _voxels(thumb_tips, voxel) & _voxels(tips, voxel)
    return common, tips


def _transition_grid(hull: Hull, s: float, step: float, kernel: str) -> tuple[np.ndarray, np.ndarray]:
    """f tabulated on a grid over H_s's bounding box: an RBF through 1 on H, 0 on H_s, nodes fixed outside."""
    g = hull.centroid
    inner = hull.vertices
    outer = g + s * (inner - g)
    mid_layers = [g + t * (inner - g) for t in (0.0, 0.5)]  # interior sites keep f at 1 inside
    beyond = g + (s + 0.5 * (s - 1.0)) * (inner - g)  # and sites past H_s keep it at 0 outside
    sites = np.vstack([inner, *mid_layers, outer, beyond])
    values = np.concatenate([np.ones(len(inner) * 3), np.zeros(len(outer) * 2)])
    sites, unique = np.unique(sites, axis=0, return_index=True)
    values = values[unique]
    from scipy.interpolate import RBFInterpolator  # build time only (as ConvexHull)

    rbf = RBFInterpolator(sites, values, kernel=kernel, degree=1, smoothing=1e-9)
    lo = outer.min(axis=0) - step
    hi = outer.max(axis=0) + step
    shape = np.ceil((hi - lo) / step).astype(int) + 1
    axes = [lo[d] + step * np.arange(shape[d]) for d in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    f = np.clip(rbf(nodes), 0.0, 1.0)
    rho = hull.gauge(nodes)
    f[rho <= 1.0] = 1.0
    f[rho >= s] = 0.0
    return lo, f.reshape(tuple(shape))


def _closest_points(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    from scipy.spatial import cKDTree

    dist, idx = cKDTree(b).query(a)
    best = int(np.argmin(dist))
    return (a[best] + b[idx[best]]) / 2.0, float(dist[best])


def build_workspaces(primary: HandKinematics, target: HandKinematics, params: MappingParameters) -> Workspaces:
    """Sample, voxelize, intersect, hull and tabulate every thumb–finger pair of both hands."""
    from scipy.spatial import QhullError  # build time only (as ConvexHull)

    started = time.perf_counter()
    per_joint, voxel = params.samples_per_joint, params.voxel
    ph_thumb = finger_samples(primary, "thumb", per_joint)
    th_thumb = finger_samples(target, "thumb", per_joint)
    pairs = []
    for finger in target.fingers:
        if finger == "thumb":
            continue
        source = target.config.finger(finger).source
        ph_cells, _ = _intersection(primary, source, ph_thumb, per_joint, voxel)
        if not ph_cells:
            raise ValueError(f"primary hand {primary.name!r}: thumb and {source} workspaces do not meet")
        ph_hull = _hull(ph_cells, voxel)
        th_cells, th_tips = _intersection(target, finger, th_thumb, per_joint, voxel)
        th_hull: Hull | None = None
        if len(th_cells) > 0:
            try:
                th_hull = _hull(th_cells, voxel)
            except QhullError:
                th_hull = None
        if th_hull is not None:
            th_g = th_hull.centroid
            ph_rel = ph_hull.vertices[:, G_AXIS] - ph_hull.centroid[G_AXIS]
            th_rel = th_hull.vertices[:, G_AXIS] - th_g[G_AXIS]
            b = max(th_rel.max() / ph_rel.max(), th_rel.min() / ph_rel.min())
        else:
            th_g, gap = _closest_points(th_thumb, th_tips)
            log.warning("%s: thumb and %s workspaces do not meet (closest %.1f mm)", target.name, finger, gap * 1e3)
            b = 1.0
        origin, grid = _transition_grid(ph_hull, params.s, voxel, params.rbf_kernel)
        pairs.append(
            PairWorkspace(
                finger,
                source,
                ph_hull,
                th_hull,
                np.asarray(th_g),
                float(b),
                origin,
                voxel,
                grid,
                len(ph_cells),
                len(th_cells),
            )
        )
    return Workspaces(tuple(pairs), workspace_key(primary, target, params), time.perf_counter() - started)


# --- cache ----------------------------------------------------------------------------------------------------


def workspace_key(primary: HandKinematics, target: HandKinematics, params: MappingParameters) -> str:
    fields = json.dumps({"v": FORMAT_VERSION, **params.workspace_key()}, sort_keys=True).encode()
    return model_digest((primary, target), fields).hexdigest()[:32]


def _hull_arrays(prefix: str, hull: Hull | None) -> dict[str, np.ndarray]:
    if hull is None:
        return {}
    return {
        f"{prefix}_eq": hull.equations,
        f"{prefix}_v": hull.vertices,
        f"{prefix}_g": hull.centroid,
        f"{prefix}_vol": np.array(hull.volume),
    }


def _hull_from(data: dict, prefix: str) -> Hull | None:
    if f"{prefix}_eq" not in data:
        return None
    return Hull(data[f"{prefix}_eq"], data[f"{prefix}_v"], data[f"{prefix}_g"], float(data[f"{prefix}_vol"]))


def save(ws: Workspaces, path: Path) -> None:
    arrays: dict[str, np.ndarray] = {}
    meta = {"key": ws.key, "build_seconds": ws.build_seconds, "pairs": []}
    for i, p in enumerate(ws.pairs):
        meta["pairs"].append(
            {
                "finger": p.finger,
                "source": p.source,
                "b": p.b,
                "grid_step": p.grid_step,
                "ph_voxels": p.ph_voxels,
                "th_voxels": p.th_voxels,
            }
        )
        arrays.update(_hull_arrays(f"p{i}_ph", p.ph_hull))
        arrays.update(_hull_arrays(f"p{i}_th", p.th_hull))
        arrays[f"p{i}_thg"] = p.th_centroid
        arrays[f"p{i}_origin"] = p.grid_origin
        arrays[f"p{i}_grid"] = p.grid
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)
    write_atomically(path, buffer.getvalue())


def load(path: Path) -> Workspaces:
    with np.load(path) as npz:
        data = {k: npz[k] for k in npz.files}
    meta = json.loads(bytes(data["meta"]).decode())
    pairs = []
    for i, p in enumerate(meta["pairs"]):
        pairs.append(
            PairWorkspace(
                p["finger"],
                p["source"],
                _hull_from(data, f"p{i}_ph"),
                _hull_from(data, f"p{i}_th"),
                data[f"p{i}_thg"],
                p["b"],
                data[f"p{i}_origin"],
                p["grid_step"],
                data[f"p{i}_grid"],
                int(p.get("ph_voxels", 0)),
                int(p.get("th_voxels", 0)),
            )
        )
    return Workspaces(tuple(pairs), meta["key"], meta["build_seconds"])


def cache_path(primary: HandKinematics, target: HandKinematics, params: MappingParameters) -> Path:
    """Where the workspaces of this hand pair and parameters are cached (the file may not exist yet)."""
    key = workspace_key(primary, target, params)
    return cache_dir() / "workspaces" / f"{primary.name}--{target.name}--{key}.npz"


def load_or_build(
    primary: HandKinematics, target: HandKinematics, params: MappingParameters
) -> tuple[Workspaces, bool]:
    """The cached workspaces of this hand pair and parameters, built and cached when missing. (data, from_cache)"""
    key = workspace_key(primary, target, params)
    path = cache_path(primary, target, params)
    if path.is_file():
        try:
            ws = load(path)
            if ws.key == key:
                return ws, True
        except (OSError, ValueError, KeyError) as exc:
            log.warning("workspace cache %s unreadable (%s): rebuilding", path, exc)
    ws = build_workspaces(primary, target, params)
    try:
        save(ws, path)
    except OSError as exc:
        log.warning("cannot write the workspace cache %s (%s); continuing without it", path, exc)
    return ws, False


# --- per frame --------------------------------------------------------------------------------------------------


class WorkspaceCartesian:
    """Per-frame targets and gains of the workspace-based realization, for every pair at once."""

    def __init__(self, primary: HandKinematics, target: HandKinematics, ws: Workspaces):
        self.ws = ws
        ph_index = {f: i for i, f in enumerate(primary.fingers)}
        self.ph_thumb = ph_index["thumb"]
        self.th_thumb = target.fingers.index("thumb")
        self.th_rows = np.array([target.fingers.index(p.finger) for p in ws.pairs], dtype=np.intp)
        self.ph_rows = np.array([ph_index[p.source] for p in ws.pairs], dtype=np.intp)
        self.ph_g = np.array([p.ph_hull.centroid for p in ws.pairs])
        self.th_g = np.array([p.th_centroid for p in ws.pairs])
        self.b = np.array([p.b for p in ws.pairs])
        self.n_fingers = len(target.fingers)
        # All pairs' grids in one flat array, so that f for every pair is one vectorized look-up.
        self.origins = np.array([p.grid_origin for p in ws.pairs])
        self.steps = np.array([p.grid_step for p in ws.pairs])
        self.shapes = np.array([p.grid.shape for p in ws.pairs], dtype=np.intp)
        sizes = np.prod(self.shapes, axis=1)
        self.starts = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.intp)
        self.flat = np.concatenate([p.grid.ravel() for p in ws.pairs])
        for p in ws.pairs:  # the look-up relies on it (the grid spans H_s's bounding box and a step more)
            g = p.grid
            border = (g[0], g[-1], g[:, 0], g[:, -1], g[:, :, 0], g[:, :, -1])
            if any(face.any() for face in border):
                raise ValueError(f"workspace grid of pair {p.finger!r}: nonzero f on the grid's border")
        self.strides = np.stack(
            [self.shapes[:, 1] * self.shapes[:, 2], self.shapes[:, 2], np.ones(len(ws.pairs), dtype=np.intp)], axis=1
        )
        corners = np.array([(dx, dy, dz) for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)], dtype=np.intp)
        self.corners = corners
        both = np.concatenate([np.arange(len(ws.pairs))] * 2)  # evaluate's points: every pair's thumb, then finger
        self._pattern = self._layout(both)
        self._points = np.concatenate([np.full(len(ws.pairs), self.ph_thumb), self.ph_rows])  # PH tip rows of those
        # The TH hulls' facets, padded to one (P, m, 4) array, for projecting the thumb targets into TH H.
        hulls = [p.th_hull for p in ws.pairs]
        m = max((len(h.equations) for h in hulls if h is not None), default=1)
        self.th_normals = np.zeros((len(hulls), m, 3))
        self.th_heights = np.ones((len(hulls), m))  # padding: a facet that never bounds (its ratio is 0)
        self.projects = np.array([h is not None for h in hulls])
        for i, h in enumerate(hulls):
            if h is None:
                continue
            eq = h.equations
            self.th_normals[i, : len(eq)] = eq[:, :3]
            self.th_heights[i, : len(eq)] = -(eq[:, :3] @ self.th_g[i] + eq[:, 3])

    def project(self, points: np.ndarray) -> np.ndarray:
        """Each pair's point (P, 3) pulled radially towards TH g into TH H where it lies outside (continuous)."""
        rel = points - self.th_g
        rho = np.max(np.einsum("pmd,pd->pm", self.th_normals, rel) / self.th_heights, axis=1)
        scale = np.where(self.projects & (rho > 1.0), 1.0 / np.maximum(rho, 1e-12), 1.0)
        return self.th_g + scale[:, None] * rel

    def transition(self, points: np.ndarray, pair_rows: np.ndarray) -> np.ndarray:
        """f of each point (N, 3) in its pair's grid (pair_rows (N,)), trilinear; 0 outside the grid."""
        return self._transition(points, *self._layout(pair_rows))

    def _layout(self, pair_rows: np.ndarray) -> tuple[np.ndarray, ...]:
        """Per point: its grid's origin, inverse step, last node index (float), flat start, strides and 8 corner
        offsets."""
        stride = self.strides[pair_rows]
        return (
            self.origins[pair_rows],
            1.0 / self.steps[pair_rows, None],
            (self.shapes[pair_rows] - 1).astype(float),
            self.starts[pair_rows],
            stride,
            stride @ self.corners.T,
        )

    def _transition(self, points, origin, inv_step, last, start, stride, corner_offsets) -> np.ndarray:
        # A point outside its grid is clamped onto the grid's border, whose nodes are all 0 (checked in __init__):
        # f is exactly 0 there with no mask, and a point inside reads the same cell and fraction as unclamped.
        rel = np.minimum(np.maximum((points - origin) * inv_step, 0.0), last)
        cell = np.minimum(np.floor(rel), last - 1.0)
        frac = rel - cell
        v = self.flat[(start + (cell.astype(np.intp) * stride).sum(axis=1))[:, None] + corner_offsets]  # (N, 8)
        # Trilinear: interpolate along x, then y, then z (corner index = 4 dx + 2 dy + dz).
        fx, fy, fz = frac[:, 0:1], frac[:, 1:2], frac[:, 2]
        v = v[:, :4] + fx * (v[:, 4:] - v[:, :4])
        v = v[:, :2] + fy * (v[:, 2:] - v[:, :2])
        return v[:, 0] + fz * (v[:, 1] - v[:, 0])

    def gains(self, ph_tips: np.ndarray) -> np.ndarray:
        """k (F_TH,) for the PH tips (F_PH, 3): each finger's its pair's (eqs. 21-22), the thumb's the largest."""
        n = len(self.ph_rows)
        f = self._transition(ph_tips[self._points], *self._pattern)
        k_pair = workspace_gain(np.minimum(f[:n], f[n:]))
        k = np.zeros(self.n_fingers)
        k[self.th_rows] = k_pair
        k[self.th_thumb] = k_pair.max(initial=0.0)
        return k

    def targets(self, ph_tips: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(thumb target (3,), finger offsets from the thumb (F_TH, 3)) for the PH tips and their gains `k`."""
        p_thumb = ph_tips[self.ph_thumb]
        thumb_targets = self.th_g + self.b[:, None] * (p_thumb - self.ph_g)  # eqs. 19-20
        k_pair = k[self.th_rows]
        total = k_pair.sum()
        # The thumb: its pair targets, each pulled into its TH H, k-weighted (unused where every k is 0).
        thumb = (k_pair @ self.project(thumb_targets)) / total if total > 0 else thumb_targets.mean(axis=0)
        offsets = np.zeros((self.n_fingers, 3))
        offsets[self.th_rows] = self.b[:, None] * (ph_tips[self.ph_rows] - p_thumb)
        return thumb, offsets
