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
  its centre), or, for a surveyed polyline, the exact distance to its nearest segment. That
  distance is 1-Lipschitz in the point, so once a search has found the nearest segment with
  every other one at least L away, every other one stays at least L − T away (T the distance
  travelled since): per pair only that segment's distance d is computed, in a branch-free loop
  over the λ, and while d < L − T it is the nearest. The search — among the candidates of a
  precomputed grid cell (:mod:`pipeline.core.segment_grid`), which also bounds L — runs only
  when that fails (one pair in 18 on the benchmark's paths, mostly in the 1° arcs of the
  corners, where the next segment is nearly as near). Certifying a window of
  neighbouring segments instead, to search less often in the corners, was measured slower:
  each sample then measures the whole window.

Agreement with the single-λ path is at rounding level (scores equal to ~1e-10 relative,
tests/test_sweep.py; the polyline's distances are the same minimum of the same computed
squared distances as the grid search's), not an approximation. The 95th percentile (nearest
rank) is selected exactly by a histogram of |XTE| by its float32 exponent and top 7 mantissa
bits: the bin that holds the rank is found from the counts, and only the values in that bin are
partitioned. When the |XTE| of a λ block over the whole run fit in ``KEEP_BYTES`` (256 MB, 8
bytes per sample and λ; the block shrinks to fit, down to ``MIN_KEEP_BLOCK`` λ), they are kept
and that bin's values are read back from them (one pass). Otherwise a second pass recomputes the
paths and keeps only the values in the bin (for the polyline skipping the distances that stay,
by the same Lipschitz argument, below the bin), so memory is O(λ × bins) however long the log
(a 1-hour run at 1 kHz, 3.6 M samples, takes two passes: 81 λ on a polyline measured a peak RSS
of 0.5 GB, inputs included).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.metrics import METRIC_KEYS
from pipeline.core.navigate import Pose2D
from pipeline.core.segment_grid import (
    _REL,
    boxes_nearest,
    build_grid,
    chunk_boxes,
    nearest_batch,
    polyline_index,
)
from pipeline.frames import G
from pipeline.jit import numba

# Histogram keys: the top 16 bits of |XTE| as float32 (sign 0, 8 exponent bits, 7 mantissa
# bits), so each bin spans 1/128 of an octave. Keys are clipped to [1 µm, 131 km); values
# outside fall in the edge bins, which only makes those bins wider — selection stays exact.
_KEY_LO = (127 - 20) << 7  # 2^-20 m
_KEY_HI = (127 + 17) << 7  # 2^17 m
N_BINS = _KEY_HI - _KEY_LO
#: Memory for the |XTE| of one λ block over the whole run (8 bytes per sample and λ), the
#: one-pass 95th percentile's buffer; with MIN_KEEP_BLOCK it takes runs up to 2.1 M samples
#: (35 min at 1 kHz) in one pass, and a sweep job stays far inside 2 GB. Longer runs take two.
KEEP_BYTES = 256 << 20
#: Fewer λ per block than this (unless the grid or lambda_block has fewer): two passes of full
#: blocks instead. Measured on a 1-hour 1 kHz polyline run: one pass in blocks of 9 λ took 25 %
#: longer than two passes in blocks of 32; blocks of 16 as long.
MIN_KEEP_BLOCK = 16
CHUNK = 2048  # samples per inner block: |XTE| of CHUNK × λ-block stays in L2 between the passes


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


@numba.njit(cache=True, nogil=True)
def polyline_distance(px, py, seg, grid, start, cand, cand_d):
    """Distance from (px, py) to the nearest of the segments ``seg``, exactly
    (:func:`pipeline.core.segment_grid.nearest_batch`)."""
    d2 = np.empty(1)
    q = np.empty(1, np.int64)
    nearest_batch(np.array([px]), np.array([py]), seg, grid, start, cand, cand_d, d2, q)
    return math.sqrt(d2[0])


def polyline_grid(
    a: NDArray, b: NDArray, margin_m: float = 100.0, max_cells: int = 400_000
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Segments a → b (each (S, 2)) and a candidate grid over their bounding box plus
    ``margin_m``: (seg, grid, start, cand, cand_d) of :func:`pipeline.core.segment_grid.build_grid`.
    ``seg`` rows are (ax, ay, dx, dy, 1/|d|²); ``cand``/``cand_d`` list each cell's candidate
    segments and their distances to its centre. Cells are at least 1 m and as small as
    ``max_cells`` allows."""
    return build_grid(a, b, margin_m=margin_m, max_cells=max_cells)


@numba.njit(inline="always")
def _d2(px, py, s0, s1, s2, s3, s4):
    """seg_d2 of segment row (s0 … s4): the same operations, so the same rounding."""
    ex = px - s0
    ey = py - s1
    t = min(max((ex * s2 + ey * s3) * s4, 0.0), 1.0)
    fx = ex - t * s2
    fy = ey - t * s3
    return fx * fx + fy * fy


@numba.njit(cache=True, nogil=True)
def _far(c, geo, seg, start, cand):
    """A lower bound of the distance from any point of cell c to every segment *not* in its
    list: √(min over the list of the segment's largest distance to the cell's corners).

    The build (:func:`pipeline.core.segment_grid._build`) drops a segment from a cell only if
    its distance to the (slightly enlarged) cell exceeds that minimum over the whole subset it
    pruned (the segment that attains it is kept, since its lower bound is below its upper bound;
    the coarse cell's minimum is no smaller than the fine cell's), so every dropped segment is
    farther than this from every point of the cell."""
    cell = geo[2]
    ny = int(geo[4])
    x0 = geo[0] + (c // ny) * cell
    y0 = geo[1] + (c % ny) * cell
    x1 = x0 + cell
    y1 = y0 + cell
    ub = np.inf
    for m in range(start[c], start[c + 1]):
        q = cand[m]
        s0, s1, s2, s3, s4 = seg[q, 0], seg[q, 1], seg[q, 2], seg[q, 3], seg[q, 4]
        u = max(
            _d2(x0, y0, s0, s1, s2, s3, s4), _d2(x0, y1, s0, s1, s2, s3, s4),
            _d2(x1, y0, s0, s1, s2, s3, s4), _d2(x1, y1, s0, s1, s2, s3, s4),
        )  # fmt: skip
        ub = min(ub, u)
    return math.sqrt(ub)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _advance_polyline(
    st, n_off, first, lam2, c2, w, quarter_dt, step, cos2_min, geo, seg, start, cand, cand_d,
    far, cs, cert, thr, budget, boxes, lb2, i0, i1, xs,
):  # fmt: skip
    """As :func:`_advance`, with |XTE| the distance to a polyline (``geo`` = grid of
    :func:`polyline_grid` and the road half width; positions x north, y east, ψ from north).

    Per sample, the steps of all λ first (a branch-free loop that runs in SIMD lanes), then
    their distances. A distance is the minimum over the segments of seg_d2 (as computed by
    :func:`pipeline.core.segment_grid.nearest_batch`), found without a search while a
    certificate holds: the distance to a polyline's segment is 1-Lipschitz in the point, so if
    at some sample every segment but the nearest (its row of ``seg`` held in ``cs[:, j]``) is
    at least L away, each stays at least L − T away, T the distance travelled since (a step
    moves the point by at most |step|). ``cert[j]`` holds L − T (less margins far above the
    rounding of the distances); that segment's distance d, computed for all λ in a branch-free
    loop, is the smallest while d < L − T (with a relative margin, so no other segment's
    computed distance can be the smaller one). Where that fails (or at a NaN), the grid search
    of nearest_batch, which also gives L: the second smallest distance measured, bounded by the
    early-exit bound of the candidates it skips and by :func:`_far` for the segments outside the
    cell's list (filled in ``far`` on a cell's first visit); outside the grid the boxes of
    consecutive segments (``boxes``, :func:`pipeline.core.segment_grid.boxes_nearest`). Only
    distances are needed, so ties between segments need no rule here.

    With ``thr`` empty every |XTE| is exact (the first or only pass). Otherwise (the second
    pass, which needs only the values in bin ``target[j]``, whose lower edge is ``thr[j]``),
    |XTE| being 1-Lipschitz likewise, after an exact value D at some sample |XTE| stays below the
    edge while the distance travelled since is below thr − D, and 0 (a value below the bin too)
    is written without any distance; ``budget[j]`` holds what is left of it. The statistics of
    that pass are then not the path's, and the caller discards them.
    """
    r_prev, za, zb, pa, pb, ss, pk = st[0], st[1], st[2], st[3], st[4], st[5], st[6]
    gx, gy, inv_cell, nx, ny, hw = geo[0], geo[1], 1.0 / geo[2], geo[3], geo[4], geo[5]
    ny_i = int(ny)
    # Pruning slack as in nearest_batch: half the cell's diagonal, enlarged by the bounds' slack.
    rho = geo[2] * (0.5 * math.sqrt(2.0)) * (1.0 + _REL) + _REL
    tie = 1.0 + 4.0 * _REL
    n_seg = seg.shape[0]
    k = lam2.shape[0]
    bounded = thr.shape[0] > 0
    d2s = np.empty(k)
    for i in range(i0, i1):
        qd, s, ci, wi = quarter_dt[i - 1], step[i - 1], c2[i], w[i]
        row = xs[i - i0]
        ds = abs(s) * (1.0 + 1e-9)
        # The steps of _basic_step, written out: calling it here (arrays passed) measured twice
        # as slow, the loop then leaving SIMD lanes.
        for j in range(k):
            r = wi / math.sqrt(max(1.0 - lam2[j] * ci, cos2_min))
            h = (r + r_prev[j]) * qd
            r_prev[j] = r
            h2 = h * h
            ch = 1.0 - h2 * (0.5 - h2 * (1.0 / 24.0 - h2 * (1.0 / 720.0 - h2 / 40320.0)))
            sinc = 1.0 - h2 * (1.0 / 6.0 - h2 * (1.0 / 120.0 - h2 * (1.0 / 5040.0 - h2 / 362880.0)))
            sh = h * sinc
            ma = za[j] * ch - zb[j] * sh
            mb = za[j] * sh + zb[j] * ch
            za[j] = ma * ch - mb * sh
            zb[j] = ma * sh + mb * ch
            d = s * sinc
            pa[j] += d * ma
            pb[j] += d * mb
        # The certified segments' distances (branch-free, in SIMD lanes: their rows are held
        # per λ in ``cs``), then the searches where a certificate ran out, then the scores.
        for j in range(k):
            cert[j] -= ds
            budget[j] -= ds
            d2s[j] = _d2(pa[j], pb[j], cs[0, j], cs[1, j], cs[2, j], cs[3, j], cs[4, j])
        for j in range(k):
            ell = cert[j]
            if (bounded and budget[j] > 0.0) or (ell > 0.0 and ell * ell > d2s[j] * tie):
                continue
            xa = pa[j]
            xb = pb[j]
            best = np.inf
            sec = np.inf  # the second smallest distance², or a lower bound of it
            bq = n_seg
            # The cell by a product with 1/cell, not a division: a point within rounding
            # of a border may land in the neighbour cell, whose list holds every segment
            # nearest to a point of that cell enlarged by 1e-9 of its size (_build).
            fx = (xa - gx) * inv_cell
            fy = (xb - gy) * inv_cell
            if fx >= 0.0 and fy >= 0.0 and fx < nx and fy < ny:
                c = int(fx) * ny_i + int(fy)
                f = far[c]
                if not f >= 0.0:
                    f = _far(c, geo, seg, start, cand)
                    far[c] = f
                sec = f * f
                for m in range(start[c], start[c + 1]):
                    bound = cand_d[m] - rho
                    if bound > 0.0 and bound * bound > max(sec, best) * tie:
                        break  # this and every later candidate are farther than both
                    q = cand[m]
                    d2 = _d2(xa, xb, seg[q, 0], seg[q, 1], seg[q, 2], seg[q, 3], seg[q, 4])
                    if d2 < best:
                        sec = min(sec, best)
                        best = d2
                        bq = q
                    else:
                        sec = min(sec, d2)
            else:
                best, bq, sec = boxes_nearest(xa, xb, seg, boxes, lb2)
            d2s[j] = best
            if bq < n_seg:
                for r in range(5):
                    cs[r, j] = seg[bq, r]
                cert[j] = math.sqrt(sec) * (1.0 - 1e-9) - 1e-9
            else:  # a NaN point: no segment compares nearer; search again next time
                cert[j] = -1.0
        if bounded:
            for j in range(k):
                if budget[j] > 0.0:
                    row[j] = 0.0
                else:
                    x = math.sqrt(d2s[j])
                    row[j] = x
                    # Below the edge by a margin that float32 rounding cannot cross.
                    budget[j] = thr[j] * (1.0 - 1e-6) - x
        else:
            for j in range(k):
                _score(i, j, math.sqrt(d2s[j]), row, ss, pk, n_off, first, hw)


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
def _collect_bin(xs, keys, target, fill, cand):
    """Append the values of each column j of ``xs`` whose key (``keys``) is ``target[j]`` to
    ``cand`` at ``fill[j]`` (advanced)."""
    for i in range(xs.shape[0]):
        for j in range(xs.shape[1]):
            if keys[i, j] == target[j]:
                cand[fill[j]] = xs[i, j]
                fill[j] += 1


@numba.njit(cache=True, nogil=True)
def _collect_kept(kept, target, cand_off, cand):
    """The one-pass selection: the values of bin ``target[j]`` of each λ's kept |XTE| (column j
    of ``kept``), into ``cand`` (λ j's from ``cand_off[j]``)."""
    fill = cand_off[:-1].copy()
    keys = np.empty((CHUNK, kept.shape[1]), np.int64)
    for i0 in range(0, kept.shape[0], CHUNK):
        m = min(kept.shape[0], i0 + CHUNK) - i0
        _bin_keys(kept[i0 : i0 + m], keys[:m])
        _collect_bin(kept[i0 : i0 + m], keys[:m], target, fill, cand)


@numba.njit(cache=True, nogil=True)
def _sweep_pass(
    lam2, c2, w, quarter_dt, step, cos2_min, z0, psi0, x0, hw, geo, seg, start, cand_seg,
    cand_d, far, hist, target, thr, cand_off, cand, st, n_off, first, kept,
):  # fmt: skip
    """One pass over the run for a block of λ: statistics, and the histogram (``target`` < 0)
    or the candidate values of the bin ``target[j]`` of each λ (written to ``cand``).

    The geometry is the rounded block when ``seg`` is empty, else the polyline ``seg`` with its
    grid (``geo``, ``start``, ``cand_seg``, and ``far`` filled in by :func:`_advance_polyline`).
    With ``kept`` of one row per sample (else empty), every |XTE| is written there (row i,
    column j), for :func:`_collect_kept`."""
    n = c2.shape[0]
    k = lam2.shape[0]
    collect = target[0] >= 0
    block = seg.shape[0] == 0
    keep = kept.shape[0] == n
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
    budget = np.zeros(k)  # polyline, second pass: see _advance_polyline
    # Polyline: the certified nearest segment's row (seg's columns) and certificate, per λ (see
    # _advance_polyline); segment 0 until the first search.
    cs = np.empty((5, k))
    for j in range(k):
        for r in range(5):
            cs[r, j] = seg[0, r] if seg.shape[0] else 0.0
    cert = np.full(k, -1.0)
    # for the points outside the grid (segment_grid.boxes_nearest)
    boxes = chunk_boxes(seg)  # none for the block
    lb2 = np.empty(boxes.shape[0])
    chunk = np.empty((CHUNK, k))
    keys = np.empty((CHUNK, k), np.int64)
    for i0 in range(0, n, CHUNK):
        i1 = min(n, i0 + CHUNK)
        m = i1 - i0
        xs = kept[i0:i1] if keep else chunk[:m]
        lo = max(i0, 1)  # sample 0 is the start pose itself
        xs[0, :] = x0
        out = xs[lo - i0 :]
        if block:
            _advance(st, n_off, first, lam2, c2, w, quarter_dt, step, cos2_min, geo, lo, i1, out)
        else:
            _advance_polyline(
                st, n_off, first, lam2, c2, w, quarter_dt, step, cos2_min, geo, seg, start,
                cand_seg, cand_d, far, cs, cert, thr, budget, boxes, lb2, lo, i1, out,
            )  # fmt: skip
        _bin_keys(xs, keys[:m])
        if collect:
            _collect_bin(xs, keys[:m], target, fill, cand)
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
    keep_bytes: int = KEEP_BYTES,
) -> dict[str, NDArray]:
    """Scores of the Basic Algorithm for each λ in ``lambdas`` (the keys of ``xte_scores``).

    ``survey`` is a :class:`RoundedRectangle` (closed-form distance) or any survey with
    ``centreline(direction)`` and ``half_width_m`` (a surveyed polyline: exact distance to its
    segments through :func:`polyline_grid`). ``max_roll`` None raises like
    :func:`pipeline.core.roll.roll_pendulum` when λuω/g reaches 1; otherwise sin φ is clipped at
    ±sin(max_roll). ``lambda_block`` λ values are advanced together (32 fill the SIMD lanes
    well). The |XTE| of a block are kept for the 95th percentile (one pass) when they fit in
    ``keep_bytes`` (8 bytes per sample and λ; the block shrinks to fit, down to
    ``MIN_KEEP_BLOCK`` λ or ``lambda_block`` if smaller), else the paths are computed twice (two
    passes, about 0.4 MB per λ of a block whatever the run's length); the scores are the same.
    """
    from pipeline.core.geometry import direction_sign

    t_ns = np.asarray(t_ns, dtype=np.int64)
    u = np.asarray(u, dtype=np.float64)
    w = np.ascontiguousarray(omega, dtype=np.float64)
    lambdas = np.asarray(lambdas, dtype=np.float64)
    n, k_all = t_ns.size, lambdas.size
    if n == 0 or u.size != n or w.size != n:
        raise ValueError(
            f"sweep_lambda needs t_ns, u, omega of one non-zero length, got {n}, {u.size}, {w.size}"
        )
    direction_sign(direction)  # validates it; the statistics need only |XTE|, the same either way
    hw = float(survey.half_width_m)
    c = u * w / G  # eq. 2 without λ
    c2 = c * c
    cos2_min = _roll_bound(lambdas, c, c2, max_roll)
    dt = np.diff(t_ns) * 1e-9
    quarter_dt = 0.25 * dt
    step = 0.5 * (u[1:] + u[:-1]) * dt  # distance per step, as in integrate_position
    z0, psi0, x0, geo, seg, start, cand_seg, cand_d = _start_on_survey(survey, pose0, direction, hw)
    t_s = (t_ns - t_ns[0]) * 1e-9
    out = {key: np.empty(k_all) for key in METRIC_KEYS}
    out["on_road_first_lap"] = np.zeros(k_all, bool)
    # Polyline: each visited cell's bound of the segments outside its list (_far), computed
    # once per call on a cell's first visit and shared by every block and pass.
    far = np.full(start.size - 1, np.nan)
    consts = (cos2_min, z0, psi0, x0, hw, geo, seg, start, cand_seg, cand_d, far)
    block = isinstance(survey, RoundedRectangle)
    fit = min(lambda_block, k_all, keep_bytes // (8 * n))
    one_pass = fit >= min(MIN_KEEP_BLOCK, lambda_block, k_all)
    blk = fit if one_pass else lambda_block
    flat = np.empty(n * blk if one_pass else 0)
    for b in range(0, k_all, blk):
        lam2 = np.ascontiguousarray(lambdas[b : b + blk] ** 2)
        kept = flat[: n * lam2.size].reshape(n if one_pass else 0, lam2.size)
        args = (lam2, c2, w, quarter_dt, step, *consts)
        _score_lambda_block(
            out, slice(b, b + lam2.size), args, kept, one_pass, block, t_s, dist, lap_index
        )
    return out


def _roll_bound(lambdas: NDArray, c: NDArray, c2: NDArray, max_roll: float | None) -> float:
    """cos² of the largest roll allowed: 0 (none) with ``max_roll`` None, after checking that
    λuω/g stays below 1 for every λ (eq. 2 has no roll otherwise)."""
    from pipeline.core.roll import RollDomainError

    if max_roll is not None:
        return math.cos(max_roll) ** 2
    k_all = lambdas.size
    over = np.flatnonzero(np.max(lambdas**2) * c2 >= 1.0) if k_all else np.empty(0, int)
    if over.size:
        i = int(over[0])
        lam_hi = lambdas[np.argmax(np.abs(lambdas))]
        raise RollDomainError(
            f"λuω/g = {lam_hi * c[i]:.3f} at sample {i}: |λuω/g| must stay below 1 for eq. 2"
        )
    return 0.0


def _start_on_survey(survey: Any, pose0: Pose2D, direction: str, hw: float) -> tuple:
    """The start pose in the kernel's frame and the survey's geometry: the block's (closed
    form, in its own frame from its centre) or a polyline's (segments and their grid)."""
    xy0 = (np.array(pose0.x), np.array(pose0.y))
    if isinstance(survey, RoundedRectangle):
        ha, hb, rc = 0.5 * survey.length_m, 0.5 * survey.width_m, survey.corner_radius_m
        a0, b0 = (float(v) for v in survey.to_local(*xy0))
        z0 = np.array([a0 - ha, b0 - hb])  # in the block's frame, from its centre
        psi0 = pose0.psi - survey.heading
        x0 = abs(float(survey.signed_distance(*xy0)))
        geo = np.array([ha - rc, hb - rc, rc, hw])
        seg, start, cand_seg = np.zeros((0, 5)), np.zeros(1, np.int64), np.zeros(0, np.int32)
        cand_d = np.zeros(0)
        return z0, psi0, x0, geo, seg, start, cand_seg, cand_d
    a, b = survey.centreline(direction).segments()
    if len(a) == 0:
        raise ValueError("sweep_lambda: the survey's centreline has no segment")
    seg, grid, start, cand_seg, cand_d, _ = polyline_index(a, b)  # cached per survey
    geo = np.append(grid, hw)
    z0 = np.array([pose0.x, pose0.y], dtype=np.float64)
    x0 = float(polyline_distance(z0[0], z0[1], seg, geo, start, cand_seg, cand_d))
    return z0, pose0.psi, x0, geo, seg, start, cand_seg, cand_d


def _score_lambda_block(
    out: dict[str, NDArray],
    sl: slice,
    args: tuple,
    kept: NDArray,
    one_pass: bool,
    block: bool,
    t_s: NDArray,
    dist: NDArray,
    lap_index: int | None,
) -> None:
    """One block of λ: the compiled pass (a second one for the 95th percentile when the |XTE|
    were not kept), then the block's scores into ``out[key][sl]``."""
    n, k = t_s.size, args[0].size
    k95 = int(np.ceil(0.95 * n)) - 1  # nearest rank, as xte_scores
    st = np.zeros((7, k))
    n_off = np.zeros(k, np.int64)
    first = np.zeros(k, np.int64)
    hist = np.zeros((k, N_BINS), np.int64)
    no_target = np.full(k, -1, np.int64)
    empty = np.zeros(1)
    no_thr = np.zeros(0)
    _sweep_pass(
        *args, hist, no_target, no_thr, np.zeros(k + 1, np.int64), empty, st, n_off, first,
        kept,
    )  # fmt: skip
    # The bin holding the k95-th value, and how many values lie below it.
    cum = np.cumsum(hist, axis=1)
    target = np.argmax(cum > k95, axis=1).astype(np.int64)
    rows = np.arange(k)
    below = cum[rows, target] - hist[rows, target]
    cand_off = np.concatenate([[0], np.cumsum(hist[rows, target])]).astype(np.int64)
    cand = np.empty(int(cand_off[-1]))
    # A value is below bin ``target`` iff its float32 is below the bin's lower edge (the
    # keys are its top bits); the edge bin 0 also holds everything smaller, so no edge.
    edge = ((target + _KEY_LO) << 16).astype(np.uint32).view(np.float32)
    thr = np.where(target > 0, edge, 0.0).astype(np.float64) if not block else no_thr
    if one_pass:
        _collect_kept(kept, target, cand_off, cand)
    else:
        st2, n_off2, first2 = np.zeros((7, k)), np.zeros(k, np.int64), np.zeros(k, np.int64)
        _sweep_pass(*args, hist, target, thr, cand_off, cand, st2, n_off2, first2, kept)
    b = sl.start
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
