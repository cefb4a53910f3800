"""The workspace-based realization per frame (eqs. 19-22): targets and gains of every thumb–finger pair at once.

A translation, a scale and a table look-up per pair, on the data built by `workspace_build` and cached by
`workspace_cache`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from shared.algorithms.mapping.gains import workspace_gain
from shared.algorithms.mapping.workspace_data import Workspaces
from shared.core.sides import as_right
from shared.models.hands import HandKinematics
from shared.models.hands.tree import kernel_array
from shared.models.hands.tree_kernel import JIT


@njit(**JIT)
def trilinear(points, origin, inv_step, last, start, stride, corner_offsets, flat):
    """f of each point (N, 3) in its grid (the per-point layout of `WorkspaceCartesian._layout`), trilinear; 0
    outside the grid. A point outside is clamped onto the grid's border, whose nodes are all 0 (checked in
    `WorkspaceCartesian.__init__`): f is exactly 0 there with no mask, and a point inside reads the same cell and
    fraction as unclamped."""
    out = np.empty(len(points))
    v = np.empty(8)
    frac = np.empty(3)
    for i in range(len(points)):
        index = start[i]
        for d in range(3):
            rel = min(max((points[i, d] - origin[i, d]) * inv_step[i, 0], 0.0), last[i, d])
            cell = min(math.floor(rel), last[i, d] - 1.0)
            frac[d] = rel - cell
            index += int(cell) * stride[i, d]
        for c in range(8):
            v[c] = flat[index + corner_offsets[i, c]]
        # Along x, then y, then z (corner index = 4 dx + 2 dy + dz).
        for c in range(4):
            v[c] = v[c] + frac[0] * (v[c + 4] - v[c])
        for c in range(2):
            v[c] = v[c] + frac[1] * (v[c + 2] - v[c])
        out[i] = v[0] + frac[2] * (v[1] - v[0])
    return out


@njit(**JIT)
def pair_gains(ph_tips, points, origin, inv_step, last, start, stride, corner_offsets, flat, th_rows, th_thumb,
               n_fingers):  # fmt: skip
    """k (F_TH,): each pair's from the lower of its thumb's and its finger's f (`points`: every pair's PH thumb
    row, then every pair's finger row), the TH thumb's the largest pair gain."""
    n = len(th_rows)
    f = trilinear(ph_tips[points], origin, inv_step, last, start, stride, corner_offsets, flat)
    k_pair = workspace_gain(np.minimum(f[:n], f[n:]))
    k = np.zeros(n_fingers)
    top = 0.0
    for p in range(n):
        k[th_rows[p]] = k_pair[p]
        top = max(top, k_pair[p])
    k[th_thumb] = top
    return k


class WorkspaceCartesian:
    """Per-frame targets and gains of the workspace-based realization, for every pair at once."""

    def __init__(self, primary: HandKinematics, target: HandKinematics, ws: Workspaces):
        self.ws = ws
        # A left hand's data lies in its right twin's coordinates (workspace_build): its tips go in mirrored,
        # a left TH's targets come out mirrored back.
        self.ph_as_right, self.th_as_right = as_right(primary.config.side), as_right(target.config.side)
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
        return trilinear(kernel_array(points), *self._layout(pair_rows), self.flat)

    def _layout(
        self, pair_rows: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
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

    def gains(self, ph_tips: np.ndarray) -> np.ndarray:
        """k (F_TH,) for the PH tips (F_PH, 3): each finger's its pair's (eqs. 21-22), the thumb's the largest."""
        if self.ph_as_right is not None:
            ph_tips = ph_tips * self.ph_as_right
        return pair_gains(
            kernel_array(ph_tips), self._points, *self._pattern, self.flat, self.th_rows, self.th_thumb, self.n_fingers
        )

    def targets(self, ph_tips: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(thumb target (3,), finger offsets from the thumb (F_TH, 3)) for the PH tips and their gains `k`."""
        if self.ph_as_right is not None:
            ph_tips = ph_tips * self.ph_as_right
        p_thumb = ph_tips[self.ph_thumb]
        thumb_targets = self.th_g + self.b[:, None] * (p_thumb - self.ph_g)  # eqs. 19-20
        k_pair = k[self.th_rows]
        total = k_pair.sum()
        # The thumb: its pair targets, each pulled into its TH H, k-weighted (unused where every k is 0).
        thumb = (k_pair @ self.project(thumb_targets)) / total if total > 0 else thumb_targets.mean(axis=0)
        offsets = np.zeros((self.n_fingers, 3))
        offsets[self.th_rows] = self.b[:, None] * (ph_tips[self.ph_rows] - p_thumb)
        if self.th_as_right is not None:
            return thumb * self.th_as_right, offsets * self.th_as_right
        return thumb, offsets
