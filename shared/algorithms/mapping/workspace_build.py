"""Building the workspace-based realization's data (eqs. 19-22) for a pair of hands, per thumb–finger pair.

Each hand's fingertip workspaces are sampled over a joint-space grid and voxelized; a thumb–finger pair's
workspace is the intersection of the thumb's and the finger's voxels, and its hull H (`Hull`). Choices:
- The G frames have the hand frame's orientation permuted so that x is normal to the finger's frontal plane (the
  palm normal), y normal to its sagittal plane (the knuckle row) and z along the finger. Both G frames share this
  orientation relative to their hand frames, so T_THG · T_PHG⁻¹ is the translation g_TH − g_PH.
- A left hand's tips are sampled in its right twin's coordinates (x negated, `shared.core.sides.as_right`), and
  its data is built and read there (`workspace.WorkspaceCartesian`): a left pair's data is then its right twins'
  mirrored exactly, where the voxels and the transition grid, laid on the frame's axes, would not be.
- b makes the TH hull's extent along G-x (either side of g) fit inside the relocated PH hull scaled by b.
- f is a radial-basis-function interpolant (values 1 on and inside H, 0 on and outside H_s) tabulated on a
  regular grid of step `voxel`; grid nodes inside H are set to 1 and nodes outside H_s to 0, and f is read by
  trilinear interpolation (`workspace.WorkspaceCartesian`): continuous everywhere, O(1) per frame whatever the
  number of workspace points.
SciPy is imported inside the functions that need it: a process that loads cached workspaces skips ~0.1 s.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from shared.algorithms.mapping.parameters import MappingParameters
from shared.algorithms.mapping.workspace_data import Hull, PairWorkspace, Workspaces, workspace_key
from shared.core.sides import as_right
from shared.models.hands import HandKinematics
from shared.models.hands.digest import model_digest

log = logging.getLogger(__name__)

SAMPLE_BUDGET_JOINTS = 4  # a finger gets about samples_per_joint ** 4 samples, whatever its number of joints
G_AXIS = 2  # G-x (normal to the finger's frontal plane) is the hand frame's z, the palm normal


# Fingertip samples by (hand model digest, finger, samples per joint): they depend on nothing else, so the
# builds of one process (the evaluation's sweep of s, the PH's fingers for every target hand) sample each once.
_SAMPLES: dict[tuple[str, str, int], np.ndarray] = {}
MEMO_ENTRIES = 64  # entries of each memo at most (then it starts again)


def finger_samples(hand: HandKinematics, finger: str, per_joint: int) -> np.ndarray:
    """(N, 3) fingertip positions over a joint-space grid of the finger's actuated joints, others at neutral
    (read-only: shared by the builds of this process)."""
    key = (model_digest((hand,)).hexdigest(), finger, per_joint)
    samples = _SAMPLES.get(key)
    if samples is None:
        if len(_SAMPLES) >= MEMO_ENTRIES:
            _SAMPLES.clear()
        samples = _SAMPLES[key] = _sample_tips(hand, finger, per_joint)
        samples.setflags(write=False)
    return samples


def _sample_tips(hand: HandKinematics, finger: str, per_joint: int) -> np.ndarray:
    idx = hand.finger_joint_index[finger]
    n = max(2, round(per_joint ** (SAMPLE_BUDGET_JOINTS / len(idx))))
    axes = [np.linspace(hand.lower[i], hand.upper[i], n) for i in idx]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(idx))
    kinematics = hand.frame_kinematics()
    tip = [kinematics.tip_ids[hand.fingers.index(finger)]]
    q = hand.neutral().copy()
    root = np.empty((len(grid), 3))
    for k, values in enumerate(grid):  # this finger's tip only, in the root frame; into the hand frame at once
        q[idx] = values
        root[k] = kinematics.root_poses(q, tip)[0][0]
    tips = kinematics.to_hand(root)
    mirror = as_right(hand.config.side)
    return tips if mirror is None else tips * mirror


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


# The primary hand's side of a pair (its intersection's voxel count, hull and transition grid) by (PH model
# digest, finger, the parameters it depends on): the same for every target hand with a finger mapped from it.
_PRIMARY_PAIRS: dict[tuple, tuple[int, Hull, np.ndarray, np.ndarray]] = {}


def _primary_pair(
    primary: HandKinematics, source: str, thumb_tips: np.ndarray, params: MappingParameters
) -> tuple[int, Hull, np.ndarray, np.ndarray]:
    """(voxels in the thumb–`source` intersection, its hull H, the grid's origin [m], f on the grid)."""
    per_joint, voxel = params.samples_per_joint, params.voxel
    key = (model_digest((primary,)).hexdigest(), source, per_joint, voxel, params.s, params.rbf_kernel)
    pair = _PRIMARY_PAIRS.get(key)
    if pair is None:
        cells, _ = _intersection(primary, source, thumb_tips, per_joint, voxel)
        if not cells:
            raise ValueError(f"primary hand {primary.name!r}: thumb and {source} workspaces do not meet")
        hull = _hull(cells, voxel)
        origin, grid = _transition_grid(hull, params.s, voxel, params.rbf_kernel)
        for shared_array in (hull.equations, hull.vertices, hull.centroid, origin, grid):
            shared_array.setflags(write=False)
        if len(_PRIMARY_PAIRS) >= MEMO_ENTRIES:  # a long-lived process changing s or voxel again and again
            _PRIMARY_PAIRS.clear()
        pair = _PRIMARY_PAIRS[key] = (len(cells), hull, origin, grid)
    return pair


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
        ph_voxels, ph_hull, origin, grid = _primary_pair(primary, source, ph_thumb, params)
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
            # No hull: no common voxel (workspaces apart, or touching only, as a planar thumb's), or common voxels
            # that span no volume.
            log.warning(
                "%s: thumb and %s workspaces share no volume (%d common voxels, closest %.1f mm): b = 1, g where "
                "they come closest",
                target.name,
                finger,
                len(th_cells),
                gap * 1e3,
            )
            b = 1.0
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
                ph_voxels,
                len(th_cells),
            )
        )
    return Workspaces(tuple(pairs), workspace_key(primary, target, params), time.perf_counter() - started)
