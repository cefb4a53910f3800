"""The collision step's per-frame kernel, compiled (Numba, no fast-math: a replay computes what the live run did).

The smallest change x of the command q_in in joint space that keeps every checked pair at least `margin` apart:

    min ½ xᵀ W x  subject to  d_i(q) + g_i · (q_in + x − q) ≥ margin  for the pairs near the margin,
                              lo ≤ q_in + x ≤ hi,

W a diagonal of joint weights (the mapper weighs a pinching finger's joints up, so that the fingers in its way
give way rather than the pinch); while a finger pinches (its k > 0), W plus the cost of what the change opens of
the pinch, k μ ‖D x‖² with D the rate of its tip relative to the thumb's (`_pinch_metric`): a finger jammed
against its neighbour at its joint limit must give way, and then the thumb follows it instead of the pinch
opening (dlr_hit2's little pinch: 1.7 mm opened with W alone). The distances d_i linearized at the current
iterate q (g_i = n_i · (J_b p_b − J_a p_a), `tree_kernel.add_point_rate`) and solved again from each new iterate
(a few rounds: the linearization of a turning link undershoots). Each round's quadratic program is solved in
its dual by Hildreth's method (coordinate ascent over the constraints, the joint limits among them): a few
constraints over ≤ 30 joints, solved exactly enough in a few dozen sweeps, allocation-free and the same
operations in every process.
"""

from __future__ import annotations

import math

from numba import njit

from shared.models.hands.collision_kernel import CAPSULE, bounds_apart, box_distance, capsule_distance, shape_bounds
from shared.models.hands.tree_kernel import JIT, add_point_rate, forward

CLEAR_TOLERANCE = 1e-6  # [m] after a correction, a pair this far inside the margin counts as at it
SHORT = 1e-4  # [m] a pair the rounds leave this close to the margin is accepted (the constraints converge slowly
# where many near-parallel ones are active, a thumb along a finger); shorter, the command falls back
BISECTIONS = 16  # steps of the fall-back's search along the way from the previous command (2^-16 of it)
SWEEPS = 200  # Hildreth sweeps per round at most
METRIC_SWEEPS = 2000  # sweeps per round at most in a pinch's metric (`_metric_solve`): at 200 the Shadow hand's
# thumb–little pinch past the ring (a person's keypoints) stopped 3.9 mm short of its constraints every round, the
# command held at the previous one (the pinch 96 mm open), where ~1000-2000 clear it
METRIC_SWEEPS_FEASIBLE = 200  # from this sweep on a solve also ends where every constraint holds (within
# FEASIBLE_TOLERANCE), checked every FEASIBLE_EVERY sweeps: the rounds that converged slowly but were feasible
# at 200 sweeps end there, as before, rather than run on to 2000 for the last digits (dlr_hit2's p99 1.6 ms)
FEASIBLE_EVERY = 20
FEASIBLE_TOLERANCE = 1e-7  # [m, rad] a constraint (a pair's distance, a joint's bound) violated by this much holds
RELAXATION = 1.7  # [-] over-relaxation of those sweeps: the metric's bounds are dense rows, which plain Hildreth
# (1.0) converges on in ~10× the sweeps (dlr_hit2's little pinch: 2000 to clear what 200 at 1.7 clear)
SWEEP_TOLERANCE = 1e-12  # [rad] a sweep that moves the solution less than this ends the round's solve
RELEASE_K = 0.5  # [-] a pinch's pair (its finger's and the thumb's distal links) is no constraint from this gain
# on; below it the pair may overlap by PINCH_OVERLAP × k / RELEASE_K, down to none at k = 0: a pinch released
# (k falling to 0) is cleared on the way, not in the one frame where its pair is checked again (ubhand4's index:
# 13 mm deep while k was 1e-4, 3.4 mm left after that frame's correction)
PINCH_OVERLAP = 0.03  # [m] the overlap allowed at RELEASE_K: more than two distal links' with their tips meeting
# (dlr_hit2's 10 mm radii: 20 mm)


@njit(**JIT)
def _hildreth(rows, rhs, m, lo, hi, lam, x):
    """min ½‖x‖² s.t. rows[i] · x ≥ rhs[i] (i < m), lo ≤ x ≤ hi: x (nq,), lam (m + 2 nq,) the multipliers."""
    nq = len(x)
    x[:] = 0.0
    lam[: m + 2 * nq] = 0.0
    for _ in range(SWEEPS):
        change = 0.0
        for i in range(m):
            gg, gx = 0.0, 0.0
            for c in range(nq):
                gg += rows[i, c] * rows[i, c]
                gx += rows[i, c] * x[c]
            if gg < 1e-18:
                continue
            new = max(0.0, lam[i] + (rhs[i] - gx) / gg)
            dl = new - lam[i]
            if dl != 0.0:
                lam[i] = new
                for c in range(nq):
                    x[c] += dl * rows[i, c]
                change = max(change, abs(dl) * math.sqrt(gg))
        for c in range(nq):
            i = m + c  # x_c ≥ lo_c
            new = max(0.0, lam[i] + lo[c] - x[c])
            dl = new - lam[i]
            lam[i] = new
            x[c] += dl
            i = m + nq + c  # −x_c ≥ −hi_c
            new = max(0.0, lam[i] + x[c] - hi[c])
            dl2 = new - lam[i]
            lam[i] = new
            x[c] -= dl2
            change = max(change, abs(dl), abs(dl2))
        if change < SWEEP_TOLERANCE:
            break
    for c in range(nq):
        x[c] = min(max(x[c], lo[c]), hi[c])


@njit(**JIT)
def _constraints(parent, rotation, position, axis, source, mult, offset,
                 kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                 k, q, q_in, margin, band, o_rot, o_pos, bounds, rows, rhs, dist, work, build):  # fmt: skip
    """The closest checked pair's distance [m] at q, and (with `build`) the constraints of the pairs within
    margin + band in rows, rhs, their distances at q in dist (their count returned second). A pinch's pair counts
    from its finger's k < RELEASE_K on, its distance plus the overlap its k still allows."""
    nq = len(q)
    pa, pb, n = work[0], work[1], work[2]
    forward(parent, rotation, position, axis, source, mult, offset, q, o_rot, o_pos)
    shape_bounds(kind, joint, seg, radius, rot, half, bound_c, o_rot, o_pos, bounds)
    reach = margin + band
    m = 0
    worst = math.inf
    for p in range(len(pairs)):
        f = pair_pinch[p]
        overlap = 0.0  # [m] how far the pair may go into each other: a pinch's, fading out with its k
        if f >= 0 and k[f] > 0.0:
            if k[f] >= RELEASE_K:
                continue
            overlap = PINCH_OVERLAP * k[f] / RELEASE_K
        a, b = pairs[p, 0], pairs[p, 1]
        if bounds_apart(bound_r, bounds, a, b, reach + overlap) >= reach + overlap:
            continue
        if kind[a] == CAPSULE:
            d = capsule_distance(joint, seg, radius, o_rot, o_pos, a, b, pa, pb, n) + overlap
        else:
            d = box_distance(joint, seg, radius, rot, half, o_rot, o_pos, a, b, pa, pb, n, reach + overlap) + overlap
        worst = min(worst, d)
        if build and d < reach and m < len(rows):
            rows[m, :] = 0.0
            add_point_rate(parent, axis, source, mult, joint[b], o_rot, o_pos, pb, n, 1.0, rows[m])
            add_point_rate(parent, axis, source, mult, joint[a], o_rot, o_pos, pa, n, -1.0, rows[m])
            moved = 0.0
            for c in range(nq):
                moved += rows[m, c] * (q[c] - q_in[c])
            rhs[m] = margin - d + moved
            dist[m] = d
            m += 1
    return worst, m


@njit(**JIT)
def closest_distance(parent, rotation, position, axis, source, mult, offset,
                     kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                     k, q, reach, o_rot, o_pos, bounds, rows, rhs, dist, work):  # fmt: skip
    """The closest checked pair's signed distance [m] at q (a pinch's pair not checked where its finger's
    k ≥ RELEASE_K, below it plus the overlap its k allows);
    +inf where none is within `reach` [m] (the broad phase skips the others)."""
    worst, _m = _constraints(parent, rotation, position, axis, source, mult, offset,
                             kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                             k, q, q, 0.0, reach, o_rot, o_pos, bounds, rows, rhs, dist, work, False)  # fmt: skip
    return worst


@njit(**JIT)
def _keep(q, k, rows, dist, m, cache_rows, cache_dist, cache_q, cache_k, cache_m):
    """The cache (see `clear_pairs`) := the constraints rows, dist (m of them) built at q with the gains k."""
    for i in range(m):
        cache_dist[i] = dist[i]
        for c in range(len(q)):
            cache_rows[i, c] = rows[i, c]
    for c in range(len(q)):
        cache_q[c] = q[c]
    for f in range(len(k)):
        cache_k[f] = k[f]
    cache_m[0] = m


@njit(**JIT)
def _cached_at(q, k, cache_q, cache_k, cache_m):
    """Whether the cache holds the constraints at q with the gains k."""
    if cache_m[0] < 0:
        return False
    for c in range(len(q)):
        if cache_q[c] != q[c]:
            return False
    for f in range(len(k)):  # noqa: SIM110 (a loop: Numba compiles no generator into all())
        if cache_k[f] != k[f]:
            return False
    return True


@njit(**JIT)
def _pinch_metric(parent, axis, source, mult, o_rot, o_pos, tip_joint, tip_pos, thumb, k, weight, tip_weight,
                  metric, work):  # fmt: skip
    """metric[1] := L⁻¹ for H = L Lᵀ, H = diag(weight) + tip_weight Σ_f k_f D_fᵀ D_f [-, 1/m² · m²/rad²], D_f
    (3, nq) [m/rad] the rate of finger f's tip relative to the thumb's at the joint frames (o_rot, o_pos), over
    the fingers with k > 0: the change's cost counts what it opens of a pinch, not only how far its joints move
    (so the thumb follows a finger that has to give way, rather than the pinch opening). metric[0] is work."""
    nq = len(weight)
    h, inv = metric[0], metric[1]
    for a in range(nq):
        for c in range(nq):
            h[a, c] = 0.0
        h[a, a] = weight[a]
    point, e = work[1], work[2]
    row = inv[0]  # the row of D_f along e: scratch, until inv is filled below
    for f in range(len(k)):
        if f == thumb or k[f] <= 0.0:
            continue
        for i in range(3):
            e[0] = e[1] = e[2] = 0.0
            e[i] = 1.0
            for c in range(nq):
                row[c] = 0.0
            for end, sign in ((f, 1.0), (thumb, -1.0)):
                j = tip_joint[end]
                for c in range(3):
                    point[c] = (o_pos[j, c] + o_rot[j, c, 0] * tip_pos[end, 0] + o_rot[j, c, 1] * tip_pos[end, 1]
                                + o_rot[j, c, 2] * tip_pos[end, 2])  # fmt: skip
                add_point_rate(parent, axis, source, mult, j, o_rot, o_pos, point, e, sign, row)
            w = tip_weight * k[f]
            for a in range(nq):
                for c in range(nq):
                    h[a, c] += w * row[a] * row[c]
    # Cholesky, in place in h's lower triangle, then L⁻¹ by forward substitution
    for a in range(nq):
        for c in range(a + 1):
            v = h[a, c]
            for t in range(c):
                v -= h[a, t] * h[c, t]
            h[a, c] = math.sqrt(v) if a == c else v / h[c, c]
    for c in range(nq):
        for a in range(nq):
            if a < c:
                inv[a, c] = 0.0
                continue
            v = 1.0 if a == c else 0.0
            for t in range(c, a):
                v -= h[a, t] * inv[t, c]
            inv[a, c] = v / h[a, a]


@njit(**JIT)
def _hildreth_rows(rows, rhs, m, lam, y, norm):
    """min ½‖y‖² s.t. rows[i] · y ≥ rhs[i] (i < m): Hildreth's method over-relaxed (`RELAXATION`), as
    `_hildreth` without the bounds. norm (2, ≥ m) holds each row's ‖g‖² and ‖g‖, computed once, not each sweep."""
    nq = len(y)
    y[:] = 0.0
    lam[:m] = 0.0
    for i in range(m):
        gg = 0.0
        for c in range(nq):
            gg += rows[i, c] * rows[i, c]
        norm[0, i], norm[1, i] = gg, math.sqrt(gg)
    for sweep in range(1, METRIC_SWEEPS + 1):
        change = 0.0
        for i in range(m):
            gg = norm[0, i]
            if gg < 1e-18:
                continue
            gy = 0.0
            for c in range(nq):
                gy += rows[i, c] * y[c]
            new = max(0.0, lam[i] + RELAXATION * (rhs[i] - gy) / gg)
            dl = new - lam[i]
            if dl != 0.0:
                lam[i] = new
                for c in range(nq):
                    y[c] += dl * rows[i, c]
                change = max(change, abs(dl) * norm[1, i])
        if change < SWEEP_TOLERANCE:
            break
        if sweep >= METRIC_SWEEPS_FEASIBLE and sweep % FEASIBLE_EVERY == 0:
            short = 0.0  # the constraints' largest violation [m or rad]
            for i in range(m):
                gy = 0.0
                for c in range(nq):
                    gy += rows[i, c] * y[c]
                short = max(short, rhs[i] - gy)
            if short <= FEASIBLE_TOLERANCE:
                break


@njit(**JIT)
def _metric_solve(rows, rhs, m, inv, lo, hi, general, general_rhs, general_norm, lam, x, y):
    """min ½ xᵀ H x s.t. rows[i] · x ≥ rhs[i] (i < m), lo ≤ x ≤ hi, with inv = L⁻¹ (H = L Lᵀ): in y = Lᵀ x the
    plain problem, every constraint (the bounds too) a row of `general` (m + 2 nq, nq): g → L⁻¹ g."""
    nq = len(x)
    n = 0
    for i in range(m):
        for a in range(nq):
            v = 0.0
            for c in range(a + 1):
                v += inv[a, c] * rows[i, c]
            general[n, a] = v
        general_rhs[n] = rhs[i]
        n += 1
    for c in range(nq):  # x_c = Σ_a inv[a, c] y_a
        for a in range(nq):
            general[n, a] = inv[a, c]
            general[n + 1, a] = -inv[a, c]
        general_rhs[n], general_rhs[n + 1] = lo[c], -hi[c]
        n += 2
    _hildreth_rows(general, general_rhs, n, lam, y, general_norm)
    for c in range(nq):
        v = 0.0
        for a in range(c, nq):
            v += inv[a, c] * y[a]
        x[c] = min(max(v, lo[c]), hi[c])


@njit(**JIT)
def _box(q_in, lower, upper, trust, mapped_trust, q_safe, has_safe, k, finger_of_joint, box):
    """box (2, nq) := [lower, upper] and, with `has_safe`, within t [rad] of q_safe or no further from it than
    q_in, t = `trust` for the joints of the fingers in the IK (k > 0), `mapped_trust` for the joint-mapped ones
    (k = 0). The comparisons are numpy's `maximum` and `minimum` (the first operand where equal), so the box is
    the one the same arithmetic in numpy gives, bit for bit."""
    for c in range(len(q_in)):
        lw, up = lower[c], upper[c]
        if has_safe:
            t = trust if k[finger_of_joint[c]] > 0.0 else mapped_trust
            a = q_safe[c] - t
            a = q_in[c] if q_in[c] <= a else a
            lw = lw if lw >= a else a
            b = q_safe[c] + t
            b = q_in[c] if q_in[c] >= b else b
            up = up if up <= b else b
        box[0, c], box[1, c] = lw, up


@njit(**JIT)
def _clipped(q, q_in, box, out):
    """out := q clipped into box (as `numpy.clip`: the bound where q equals it); returns max |out − q_in| [rad]."""
    change = 0.0
    for c in range(len(q)):
        v = q[c] if q[c] > box[0, c] else box[0, c]
        v = v if v < box[1, c] else box[1, c]
        out[c] = v
        d = abs(v - q_in[c])
        if d > change:
            change = d
    return change


@njit(**JIT)
def clear_pairs(parent, rotation, position, axis, source, mult, offset,
                kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                finger_of_joint, pinch_weight, tip_joint, tip_pos, thumb, tip_weight,
                k, q_in, lower, upper, trust, mapped_trust, margin, band, rounds, q_safe, has_safe,
                q_out, out, box, o_rot, o_pos, bounds, rows, rhs, lam, x, lo, hi, scale, work,
                metric, general, general_rhs, general_norm, y,
                dist, cache_rows, cache_dist, cache_q, cache_k, cache_m):  # fmt: skip
    """Write into q_out (nq,) [rad] q_in changed as little as keeps every pair `margin` [m] apart within
    the box [lower, upper], the change measured with the joint weights 1 + pinch_weight k_f [-] (f =
    finger_of_joint (nq,), the finger each joint moves: a pinching finger gives way least); with `has_safe` the
    box also keeps every joint within `trust` [rad] of q_safe (`mapped_trust` for the joints of fingers with
    k = 0), or no further from it than q_in is (`_box`). Into out
    (nq,) q_out clipped exactly into that box (the rounds' projections can leave a rounding's worth outside).
    Returns (rounds, the largest |out − q_in| [rad]), rounds the rounds it took (0: no pair within the margin,
    q_out, out and box untouched, the change 0); −1 if the rounds left the closest pair short of the margin
    by less than `SHORT` (q_out the last round's); −2 if they left it shorter, q_out then the clear point nearest
    the last round's on the way from `q_safe` (with `has_safe`: the previous command, inside the bounds); −3 if
    shorter and `q_safe` is not clear either, or absent (q_out the last round's: the next frame goes on from it).
    A pair whose pinch finger has k ≥ RELEASE_K is not checked, with 0 < k < RELEASE_K it may overlap by
    PINCH_OVERLAP k / RELEASE_K; pairs closer than margin + band [m] are constraints (so
    that clearing one does not push a near one in). Buffers: box (2, nq) the box's bounds, o_rot (J, 3, 3),
    o_pos (J, 3), bounds (S, 9),
    rows (R, nq), rhs (R,), lam (R + 2 nq,), x, lo, hi, scale (nq,), work (3, 3); at most R constraints a round
    (R bounds a frame's cost; pairs beyond it wait for the next round). dist (R,) the constraints' distances.

    The cache (cache_rows (R, nq), cache_dist (R,), cache_q (nq,), cache_k (F,), cache_m (1,) int64, −1: empty)
    keeps the constraints of the last pass of the last call, at the command it returned: the next frame's first
    round linearizes at that command (`q_safe`), and takes them from there when q_safe and k are the same,
    bit for bit (the same constraints a pass would build: one pass fewer a corrected frame, the same result)."""
    nq = len(q_in)
    q = q_out
    for c in range(nq):
        q[c] = q_in[c]
    worst, m = _constraints(parent, rotation, position, axis, source, mult, offset,
                            kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                            k, q, q_in, margin, band, o_rot, o_pos, bounds, rows, rhs, dist, work, True)  # fmt: skip
    if worst >= margin:
        _keep(q, k, rows, dist, m, cache_rows, cache_dist, cache_q, cache_k, cache_m)
        return 0, 0.0
    _box(q_in, lower, upper, trust, mapped_trust, q_safe, has_safe, k, finger_of_joint, box)
    pinching = False
    for f in range(len(k)):
        if f != thumb and k[f] > 0.0:
            pinching = True
    if pinching:  # the metric with the pinches' opening in it, at q_in (the frames forward just computed)
        for c in range(nq):
            scale[c] = 1.0 + pinch_weight * k[finger_of_joint[c]]
        _pinch_metric(parent, axis, source, mult, o_rot, o_pos, tip_joint, tip_pos, thumb, k, scale, tip_weight,
                      metric, work)  # fmt: skip
    # In y = √w x the weighted problem is the plain one: rows g/√w, bounds √w (lo, hi) (with a pinch, the
    # metric's L⁻¹ does it, in `_metric_solve`).
    for c in range(nq):
        scale[c] = 1.0 if pinching else math.sqrt(1.0 + pinch_weight * k[finger_of_joint[c]])
        lo[c] = (min(box[0, c], q_in[c]) - q_in[c]) * scale[c]
        hi[c] = (max(box[1, c], q_in[c]) - q_in[c]) * scale[c]
    cached = has_safe and _cached_at(q_safe, k, cache_q, cache_k, cache_m)
    # The first linearization at the previous command where there is one: it is clear, its pairs' normals say on
    # which side each link was, so a frame's correction continues the last one's instead of jumping to another
    # side where two are about as near (a link deep in another has two).
    if has_safe:
        for c in range(nq):
            q[c] = q_safe[c]
    for r in range(1, rounds + 1):
        if r == 1 and cached:  # the previous command's constraints, against this frame's input
            m = cache_m[0]
            for i in range(m):
                moved = 0.0
                for c in range(nq):
                    rows[i, c] = cache_rows[i, c]
                    moved += rows[i, c] * (q[c] - q_in[c])
                rhs[i] = margin - cache_dist[i] + moved
        else:
            worst, m = _constraints(parent, rotation, position, axis, source, mult, offset,
                                    kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                                    k, q, q_in, margin, band, o_rot, o_pos, bounds, rows, rhs, dist, work,
                                    True)  # fmt: skip
        if r > 1 and worst >= margin - CLEAR_TOLERANCE:
            _keep(q, k, rows, dist, m, cache_rows, cache_dist, cache_q, cache_k, cache_m)
            return r - 1, _clipped(q, q_in, box, out)
        if pinching:
            _metric_solve(rows, rhs, m, metric[1], lo, hi, general, general_rhs, general_norm, lam, x, y)
            for c in range(nq):
                q[c] = q_in[c] + x[c]
            continue
        for i in range(m):
            for c in range(nq):
                rows[i, c] /= scale[c]
        _hildreth(rows, rhs, m, lo, hi, lam, x)
        for c in range(nq):
            q[c] = q_in[c] + x[c] / scale[c]
    worst, m = _constraints(parent, rotation, position, axis, source, mult, offset,
                            kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                            k, q, q_in, margin, band, o_rot, o_pos, bounds, rows, rhs, dist, work, True)  # fmt: skip
    _keep(q, k, rows, dist, m, cache_rows, cache_dist, cache_q, cache_k, cache_m)
    if worst >= margin - CLEAR_TOLERANCE:
        return rounds, _clipped(q, q_in, box, out)
    if worst >= margin - SHORT:
        return -1, _clipped(q, q_in, box, out)
    if not has_safe:
        return -3, _clipped(q, q_in, box, out)
    cache_m[0] = -1  # the command returned below is not where the last pass ran
    for c in range(nq):
        x[c] = q[c]  # the last round's
        q[c] = q_safe[c]
    w, _m = _constraints(parent, rotation, position, axis, source, mult, offset,
                         kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                         k, q, q_in, margin, band, o_rot, o_pos, bounds, rows, rhs, dist, work, False)  # fmt: skip
    if w < margin - SHORT:  # the previous command is not clear either (a pinch's pair checked again): no fall-back
        for c in range(nq):
            q[c] = x[c]
        return -3, _clipped(q, q_in, box, out)
    # Linearized from deep inside, the rounds can fail to clear a pair (a link that went through another in one
    # frame): the point clear of every pair nearest the last round's, on the segment from the previous command,
    # by bisection (the previous command is clear: the segment's start is).
    s_clear, s_short = 0.0, 1.0
    for _ in range(BISECTIONS):
        s = 0.5 * (s_clear + s_short)
        for c in range(nq):
            q[c] = q_safe[c] + s * (x[c] - q_safe[c])
        w, _m = _constraints(parent, rotation, position, axis, source, mult, offset,
                             kind, joint, seg, radius, rot, half, bound_c, bound_r, pairs, pair_pinch,
                             k, q, q_in, margin, band, o_rot, o_pos, bounds, rows, rhs, dist, work, False)  # fmt: skip
        if w >= margin - SHORT:
            s_clear = s
        else:
            s_short = s
    for c in range(nq):
        q[c] = q_safe[c] + s_clear * (x[c] - q_safe[c])
    return -2, _clipped(q, q_in, box, out)
