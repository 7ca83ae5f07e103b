"""λ sweeps of the Basic Algorithm: every λ of a grid in one compiled pass, scoring included.

A sweep evaluates, for each λ, exactly the equations of
:func:`pipeline.core.navigate.navigate_basic` and the scores of
:func:`pipeline.core.metrics.xte_scores` — without keeping any path in memory. The λ values of
a block are advanced together, sample by sample, in a loop compiled by numba (the λ loop
innermost, so that it runs in SIMD lanes):

* cos φ = √(1 − s²) with s = λuω/g (eq. 2, sin φ clipped at ±sin(max_roll)), ψ̇ = ω / cos φ
  (eq. 3), and the heading integrated by the trapezoidal rule as in ``integrate_yaw``;
* the heading carried as the unit vector (cos ψ, sin ψ) and turned by each step's Δψ, with
  cos and sin of the half step from their Taylor series (|Δψ/2| is milliradians; the neglected
  terms are below 1e-20), so no trigonometric function is evaluated per pair;
* the position advanced by the arc step d·sinc(Δψ/2) along the mid-step heading, the same
  chord as ``integrate_position``;
* |XTE| from the rounded block's closed-form distance (positions in the block's frame, from
  its centre), or, for a surveyed polyline, the exact distance to its nearest segment, found
  among the few candidates of a precomputed grid cell (:func:`polyline_grid`).

Agreement with the single-λ path is at rounding level (scores equal to ~1e-10 relative,
tests/test_sweep.py), not an approximation. The 95th percentile (nearest rank) is selected
exactly without storing the |XTE| series: a first pass histograms |XTE| by its float32
exponent and top 7 mantissa bits, a second pass recomputes the paths and keeps only the values
in the bin that holds the rank, and those few are partitioned. Memory is O(λ × bins),
independent of the log's length.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.navigate import Pose2D
from pipeline.frames import G

# Histogram keys: the top 16 bits of |XTE| as float32 (sign 0, 8 exponent bits, 7 mantissa
# bits), so each bin spans 1/128 of an octave. Keys are clipped to [1 µm, 131 km); values
# outside fall in the edge bins, which only makes those bins wider — selection stays exact.
_KEY_LO = (127 - 20) << 7  # 2^-20 m
_KEY_HI = (127 + 17) << 7  # 2^17 m
N_BINS = _KEY_HI - _KEY_LO
CHUNK = 2048  # samples per inner block: |XTE| of CHUNK × λ-block stays in L2 between the passes
METRIC_KEYS = (
    "xte_rms_m",
    "xte_p95_m",
    "xte_max_m",
    "on_road_fraction",
    "time_to_leave_road_s",
    "distance_to_leave_road_m",
)


@numba.njit(inline="always")
def _basic_step(j, lam2, ci, wi, qd, s, cos2_min, r_prev, za, zb, pa, pb):
    """One step of λ's path j (eqs. 2, 3, trapezoidal yaw, arc step); returns its new position."""
    r = wi / math.sqrt(max(1.0 - lam2[j] * ci, cos2_min))  # eq. 3 with cos φ from eq. 2
    h = (r + r_prev[j]) * qd  # half the step's trapezoidal heading change
    r_prev[j] = r
    h2 = h * h
    ch = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0 - h2 * (1.0 / 720.0 - h2 / 40320.0)))
    sinc = 1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0 - h2 * (1.0 / 5040.0 - h2 / 362880.0)))
    sh = h * sinc
    ma = za[j] * ch - zb[j] * sh  # heading at mid step
    mb = za[j] * sh + zb[j] * ch
    za[j] = ma * ch - mb * sh  # heading at the step's end
    zb[j] = ma * sh + mb * ch
    d = s * sinc  # arc step: chord d·sinc(Δψ/2) along the mid-step heading
    xa = pa[j] + d * ma
    xb = pb[j] + d * mb
    pa[j] = xa
    pb[j] = xb
    return xa, xb


@numba.njit(inline="always")
def _score(i, j, x, row, ss, pk, n_off, first, hw):
    """Accumulate |XTE| = x of path j at sample i (row: that sample's |XTE| of every path)."""
    row[j] = x
    ss[j] += x * x
    pk[j] = max(pk[j], x)
    off = x > hw
    n_off[j] += off
    first[j] = min(first[j], i if off else first[j])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _advance(st, n_off, first, lam2, c2, w, quarter_dt, step, cos2_min, geo, i0, i1, xs):
    """Advance every λ's path from sample i0 − 1 to i1 − 1, writing |XTE| to the rounded block
    (``geo`` = half extents less the corner radius, corner radius, road half width) of
    i0 … i1 − 1 to xs.

    ``st`` rows: ψ̇ at the previous sample, cos ψ, sin ψ, a, b (position from the block's
    centre along and across its first side), Σ XTE², max |XTE|.
    """
    r_prev, za, zb, pa, pb, ss, pk = st[0], st[1], st[2], st[3], st[4], st[5], st[6]
    ea, eb, rc, hw = geo[0], geo[1], geo[2], geo[3]
    k = lam2.shape[0]
    for i in range(i0, i1):
        qd, s, ci, wi = quarter_dt[i - 1], step[i - 1], c2[i], w[i]
        row = xs[i - i0]
        for j in range(k):
            xa, xb = _basic_step(j, lam2, ci, wi, qd, s, cos2_min, r_prev, za, zb, pa, pb)
            # Closed-form distance to the rounded box (RoundedRectangle.signed_distance).
            qa = abs(xa) - ea
            qb = abs(xb) - eb
            oa = max(qa, 0.0)
            ob = max(qb, 0.0)
            x = abs(math.sqrt(oa * oa + ob * ob) + min(max(qa, qb), 0.0) - rc)
            _score(i, j, x, row, ss, pk, n_off, first, hw)


@numba.njit(inline="always")
def _segment_distance2(px, py, seg, q):
    """Squared distance from (px, py) to segment q of ``seg`` rows (ax, ay, dx, dy, 1/|d|²)."""
    dx = seg[q, 2]
    dy = seg[q, 3]
    ex = px - seg[q, 0]
    ey = py - seg[q, 1]
    t = min(max((ex * dx + ey * dy) * seg[q, 4], 0.0), 1.0)
    fx = ex - t * dx
    fy = ey - t * dy
    return fx * fx + fy * fy


@numba.njit(cache=True, nogil=True)
def polyline_distance(px, py, seg, grid, start, cand, cand_d):
    """Distance from (px, py) to the nearest of the segments ``seg``, exactly (see
    :func:`_polyline_distance`)."""
    return _polyline_distance(px, py, seg, grid, start, cand, cand_d)


@numba.njit(inline="always")
def _polyline_distance(px, py, seg, grid, start, cand, cand_d):
    """Distance from (px, py) to the nearest of the segments ``seg``, exactly. Inlined in the
    kernel: a call per pair would pay the arrays' reference counting, most of its cost.

    ``grid`` = (x0, y0, cell, nx, ny) and the CSR lists ``start``/``cand``/``cand_d`` from
    :func:`polyline_grid`: inside the grid only the cell's candidates are measured, nearest to
    the cell's centre first, until the next one's lower bound d(centre) − cell/√2 exceeds the
    best so far; outside the grid every segment is.
    """
    ix = math.floor((px - grid[0]) / grid[2])
    iy = math.floor((py - grid[1]) / grid[2])
    best = np.inf
    if 0 <= ix < grid[3] and 0 <= iy < grid[4]:
        c = int(ix) * int(grid[4]) + int(iy)
        rho = grid[2] * (0.5 * math.sqrt(2.0)) * (1.0 + 1e-9) + 1e-9
        for m in range(start[c], start[c + 1]):
            bound = cand_d[m] - rho
            if bound > 0.0 and bound * bound >= best:
                break
            best = min(best, _segment_distance2(px, py, seg, cand[m]))
    else:
        for q in range(seg.shape[0]):
            best = min(best, _segment_distance2(px, py, seg, q))
    return math.sqrt(best)


@numba.njit(cache=True, nogil=True)
def _grid_candidates(seg, x0, y0, cell, nx, ny):
    """For each cell, the segments that can be nearest to some point of it: those within
    d_min + cell·√2 of its centre (a point of the cell is within cell/√2 of the centre, so
    d(p, s*) ≤ d_min + cell/√2 and d(centre, s*) ≤ d(p, s*) + cell/√2)."""
    n_seg = seg.shape[0]
    slack = cell * math.sqrt(2.0) * (1.0 + 1e-9) + 1e-9
    d2 = np.empty(n_seg)
    start = np.zeros(nx * ny + 1, np.int64)
    for c in range(nx * ny):  # count
        lim = _cell_distances(seg, x0, y0, cell, ny, c, slack, d2)
        start[c + 1] = start[c] + np.sum(d2 <= lim)
    cand = np.empty(start[-1], np.int64)
    cand_d = np.empty(start[-1])
    for c in range(nx * ny):  # fill, each cell's list nearest to its centre first
        lim = _cell_distances(seg, x0, y0, cell, ny, c, slack, d2)
        m0 = m = start[c]
        for q in range(n_seg):
            if d2[q] <= lim:
                cand[m] = q
                cand_d[m] = math.sqrt(d2[q])
                m += 1
        order = np.argsort(cand_d[m0:m], kind="mergesort") + m0
        cand[m0:m] = cand[order]
        cand_d[m0:m] = cand_d[order]
    return start, cand, cand_d


@numba.njit(cache=True, nogil=True)
def _cell_distances(seg, x0, y0, cell, ny, c, slack, d2):
    """Squared distances from cell c's centre to every segment (into d2), and the candidate
    limit (d_min + slack)²."""
    cx = x0 + (c // ny + 0.5) * cell
    cy = y0 + (c % ny + 0.5) * cell
    dmin = np.inf
    for q in range(seg.shape[0]):
        d2[q] = _segment_distance2(cx, cy, seg, q)
        dmin = min(dmin, d2[q])
    return (math.sqrt(dmin) + slack) ** 2


def polyline_grid(
    a: NDArray, b: NDArray, margin_m: float = 100.0, max_cells: int = 400_000
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Segments a → b (each (S, 2)) and an acceleration grid over their bounding box plus
    ``margin_m``: (seg, grid, start, cand, cand_d). ``seg`` rows are (ax, ay, dx, dy, 1/|d|²);
    ``cand``/``cand_d`` list each cell's candidate segments and their distances to its centre.

    Cells are at least 1 m and as small as ``max_cells`` allows; building it costs
    cells × segments distance evaluations (about 0.3 s for the 364-vertex block).
    """
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = b - a
    inv_l2 = 1.0 / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    seg = np.ascontiguousarray(np.column_stack([a, d, inv_l2]))
    lo = np.minimum(a.min(axis=0), b.min(axis=0)) - margin_m
    hi = np.maximum(a.max(axis=0), b.max(axis=0)) + margin_m
    ext = hi - lo
    cell = max(1.0, float(np.sqrt(ext[0] * ext[1] / max_cells)))
    nx, ny = (int(np.ceil(e / cell)) for e in ext)
    start, cand, cand_d = _grid_candidates(seg, float(lo[0]), float(lo[1]), cell, nx, ny)
    return seg, np.array([lo[0], lo[1], cell, nx, ny], np.float64), start, cand, cand_d


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _advance_polyline(
    st, n_off, first, lam2, c2, w, quarter_dt, step, cos2_min, geo, seg, start, cand, cand_d,
    i0, i1, xs,
):  # fmt: skip
    """As :func:`_advance`, with |XTE| the distance to a polyline (``geo`` = grid of
    :func:`polyline_grid` and the road half width; positions x north, y east, ψ from north)."""
    r_prev, za, zb, pa, pb, ss, pk = st[0], st[1], st[2], st[3], st[4], st[5], st[6]
    hw = geo[5]
    k = lam2.shape[0]
    for i in range(i0, i1):
        qd, s, ci, wi = quarter_dt[i - 1], step[i - 1], c2[i], w[i]
        row = xs[i - i0]
        for j in range(k):
            xa, xb = _basic_step(j, lam2, ci, wi, qd, s, cos2_min, r_prev, za, zb, pa, pb)
            x = _polyline_distance(xa, xb, seg, geo, start, cand, cand_d)
            _score(i, j, x, row, ss, pk, n_off, first, hw)


@numba.njit(cache=True, nogil=True)
def _bin_keys(xs, keys32):
    """Histogram keys of a chunk of |XTE| (see ``_KEY_LO``), written to keys32 (same shape)."""
    flat = xs.ravel()
    f32 = np.empty(flat.size, np.float32)
    for i in range(flat.size):
        f32[i] = flat[i]
    bits = f32.view(np.uint32)
    kf = keys32.ravel()
    for i in range(flat.size):
        key = np.int64(bits[i] >> 16) - _KEY_LO
        kf[i] = min(max(key, 0), N_BINS - 1)


@numba.njit(cache=True, nogil=True)
def _sweep_pass(
    lam2, c2, w, quarter_dt, step, cos2_min, z0, psi0, x0, hw, geo, seg, start, cand_seg,
    cand_d, hist, target, cand_off, cand, st, n_off, first,
):  # fmt: skip
    """One pass over the run for a block of λ: statistics, and the histogram (``target`` < 0)
    or the candidate values of the bin ``target[j]`` of each λ (written to ``cand``).

    The geometry is the rounded block when ``seg`` is empty, else the polyline ``seg`` with its
    grid (``geo``, ``start``, ``cand_seg``)."""
    n = c2.shape[0]
    k = lam2.shape[0]
    collect = target[0] >= 0
    block = seg.shape[0] == 0
    for j in range(k):
        st[0, j] = w[0] / math.sqrt(max(1.0 - lam2[j] * c2[0], cos2_min))
        st[1, j] = math.cos(psi0)
        st[2, j] = math.sin(psi0)
        st[3, j] = z0[0]
        st[4, j] = z0[1]
        st[5, j] = x0 * x0
        st[6, j] = x0
        n_off[j] = 1 if x0 > hw else 0
        first[j] = 0 if x0 > hw else n
    fill = cand_off[:-1].copy()
    xs = np.empty((CHUNK, k))
    keys = np.empty((CHUNK, k), np.int64)
    for i0 in range(0, n, CHUNK):
        i1 = min(n, i0 + CHUNK)
        lo = max(i0, 1)  # sample 0 is the start pose itself
        xs[0, :] = x0
        out = xs[lo - i0 :]
        if block:
            _advance(st, n_off, first, lam2, c2, w, quarter_dt, step, cos2_min, geo, lo, i1, out)
        else:
            _advance_polyline(
                st, n_off, first, lam2, c2, w, quarter_dt, step, cos2_min, geo, seg, start,
                cand_seg, cand_d, lo, i1, out,
            )  # fmt: skip
        m = i1 - i0
        _bin_keys(xs[:m], keys[:m])
        if collect:
            for i in range(m):
                for j in range(k):
                    if keys[i, j] == target[j]:
                        cand[fill[j]] = xs[i, j]
                        fill[j] += 1
        else:
            for i in range(m):
                for j in range(k):
                    hist[j, keys[i, j]] += 1


def sweep_lambda(
    t_ns: NDArray[np.int64],
    u: NDArray,
    omega: NDArray,
    pose0: Pose2D,
    lambdas: NDArray,
    survey: RoundedRectangle | Any,
    direction: str,
    dist: NDArray,
    lap_index: int | None,
    *,
    max_roll: float | None,
    lambda_block: int = 32,
) -> dict[str, NDArray]:
    """Scores of the Basic Algorithm for each λ in ``lambdas`` (the keys of ``xte_scores``).

    ``survey`` is a :class:`RoundedRectangle` (closed-form distance) or any survey with
    ``centreline(direction)`` and ``half_width_m`` (a surveyed polyline: exact distance to its
    segments through :func:`polyline_grid`). ``max_roll`` None raises like
    :func:`pipeline.core.roll.roll_pendulum` when λuω/g reaches 1; otherwise sin φ is clipped at
    ±sin(max_roll). ``lambda_block`` λ values are advanced together (32 fill the SIMD lanes
    well; memory is about 0.4 MB per λ of a block).
    """
    from pipeline.core.geometry import _direction_sign
    from pipeline.core.roll import RollDomainError

    t_ns = np.asarray(t_ns, dtype=np.int64)
    u = np.asarray(u, dtype=np.float64)
    w = np.ascontiguousarray(omega, dtype=np.float64)
    lambdas = np.asarray(lambdas, dtype=np.float64)
    n, k_all = t_ns.size, lambdas.size
    if n == 0 or u.size != n or w.size != n:
        raise ValueError(
            f"sweep_lambda needs t_ns, u, omega of one non-zero length, got {n}, {u.size}, {w.size}"
        )
    _direction_sign(direction)  # validates it; the statistics need only |XTE|, the same either way
    hw = float(survey.half_width_m)
    c = u * w / G  # eq. 2 without λ
    c2 = c * c
    if max_roll is None:
        over = np.flatnonzero(np.max(lambdas**2) * c2 >= 1.0) if k_all else np.empty(0, int)
        if over.size:
            i = int(over[0])
            lam_hi = lambdas[np.argmax(np.abs(lambdas))]
            raise RollDomainError(
                f"λuω/g = {lam_hi * c[i]:.3f} at sample {i}: |λuω/g| must stay below 1 for eq. 2"
            )
        cos2_min = 0.0
    else:
        cos2_min = math.cos(max_roll) ** 2
    dt = np.diff(t_ns) * 1e-9
    quarter_dt = 0.25 * dt
    step = 0.5 * (u[1:] + u[:-1]) * dt  # distance per step, as in integrate_position
    xy0 = (np.array(pose0.x), np.array(pose0.y))
    if isinstance(survey, RoundedRectangle):
        ha, hb, rc = 0.5 * survey.length_m, 0.5 * survey.width_m, survey.corner_radius_m
        a0, b0 = (float(v) for v in survey.to_local(*xy0))
        z0 = np.array([a0 - ha, b0 - hb])  # in the block's frame, from its centre
        psi0 = pose0.psi - survey.heading
        x0 = abs(float(survey.signed_distance(*xy0)))
        geo = np.array([ha - rc, hb - rc, rc, hw])
        seg, start, cand_seg = np.zeros((0, 5)), np.zeros(1, np.int64), np.zeros(0, np.int64)
        cand_d = np.zeros(0)
    else:
        a, b = survey.centreline(direction).segments()
        if len(a) == 0:
            raise ValueError("sweep_lambda: the survey's centreline has no segment")
        seg, grid, start, cand_seg, cand_d = polyline_grid(a, b)
        geo = np.append(grid, hw)
        z0 = np.array([pose0.x, pose0.y], dtype=np.float64)
        psi0 = pose0.psi
        x0 = float(polyline_distance(z0[0], z0[1], seg, geo, start, cand_seg, cand_d))
    t_s = (t_ns - t_ns[0]) * 1e-9
    k95 = int(np.ceil(0.95 * n)) - 1  # nearest rank, as xte_scores
    out = {key: np.empty(k_all) for key in METRIC_KEYS}
    out["on_road_first_lap"] = np.zeros(k_all, bool)
    consts = (cos2_min, z0, psi0, x0, hw, geo, seg, start, cand_seg, cand_d)
    for b in range(0, k_all, lambda_block):
        lam2 = np.ascontiguousarray(lambdas[b : b + lambda_block] ** 2)
        k = lam2.size
        st = np.zeros((7, k))
        n_off = np.zeros(k, np.int64)
        first = np.zeros(k, np.int64)
        hist = np.zeros((k, N_BINS), np.int64)
        no_target = np.full(k, -1, np.int64)
        empty = np.zeros(1)
        args = (lam2, c2, w, quarter_dt, step, *consts)
        _sweep_pass(*args, hist, no_target, np.zeros(k + 1, np.int64), empty, st, n_off, first)
        # The bin holding the k95-th value, and how many values lie below it.
        cum = np.cumsum(hist, axis=1)
        target = np.argmax(cum > k95, axis=1).astype(np.int64)
        rows = np.arange(k)
        below = cum[rows, target] - hist[rows, target]
        cand_off = np.concatenate([[0], np.cumsum(hist[rows, target])]).astype(np.int64)
        cand = np.empty(int(cand_off[-1]))
        st2, n_off2, first2 = np.zeros((7, k)), np.zeros(k, np.int64), np.zeros(k, np.int64)
        _sweep_pass(*args, hist, target, cand_off, cand, st2, n_off2, first2)
        sl = slice(b, b + k)
        for j in range(k):
            cj = cand[cand_off[j] : cand_off[j + 1]]
            out["xte_p95_m"][b + j] = np.partition(cj, k95 - below[j])[k95 - below[j]]
        left = first < n
        fi = np.where(left, first, 0)
        out["xte_rms_m"][sl] = np.sqrt(st[5] / n)
        out["xte_max_m"][sl] = st[6]
        out["on_road_fraction"][sl] = 1.0 - n_off / n
        out["time_to_leave_road_s"][sl] = np.where(left, t_s[fi], np.nan)
        out["distance_to_leave_road_m"][sl] = np.where(left, dist[fi], np.nan)
        if lap_index is not None:
            out["on_road_first_lap"][sl] = ~left | (first > lap_index)
    return out
