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
  among the few candidates of a precomputed grid cell (:mod:`pipeline.core.segment_grid`).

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
from pipeline.core.segment_grid import build_grid, nearest_batch, polyline_index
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


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _advance_polyline(
    st, n_off, first, lam2, c2, w, quarter_dt, step, cos2_min, geo, seg, start, cand, cand_d,
    thr, budget, i0, i1, xs,
):  # fmt: skip
    """As :func:`_advance`, with |XTE| the distance to a polyline (``geo`` = grid of
    :func:`polyline_grid` and the road half width; positions x north, y east, ψ from north).

    Per sample, the steps of all λ first (a branch-free loop that runs in SIMD lanes), then the
    distances of all of them in one call (see :func:`nearest_batch` for why not one per λ).

    With ``thr`` empty every |XTE| is exact (the first pass). Otherwise (the second pass, which
    needs only the values in bin ``target[j]``, whose lower edge is ``thr[j]``) |XTE| is 1-Lipschitz
    in the position and a step moves the position by at most |step|: after an exact value D at
    some sample, |XTE| stays below the edge while the distance travelled since is below
    thr − D, and 0 (a value below the bin too) is written without any search; ``budget[j]``
    holds what is left of it. The statistics of that pass are then not the path's, and the
    caller discards them.
    """
    r_prev, za, zb, pa, pb, ss, pk = st[0], st[1], st[2], st[3], st[4], st[5], st[6]
    hw = geo[5]
    k = lam2.shape[0]
    bounded = thr.shape[0] > 0
    d2 = np.empty(k)
    q = np.empty(k, np.int64)
    todo = np.empty(k, np.int64)
    tx = np.empty(k)
    ty = np.empty(k)
    for i in range(i0, i1):
        qd, s, ci, wi = quarter_dt[i - 1], step[i - 1], c2[i], w[i]
        row = xs[i - i0]
        for j in range(k):
            _basic_step(j, lam2, ci, wi, qd, s, cos2_min, r_prev, za, zb, pa, pb)
        if bounded:
            m = 0
            ds = abs(s) * (1.0 + 1e-9)
            for j in range(k):
                budget[j] -= ds
                if budget[j] > 0.0:
                    row[j] = 0.0
                else:
                    todo[m] = j
                    tx[m] = pa[j]
                    ty[m] = pb[j]
                    m += 1
            if m > 0:
                nearest_batch(tx[:m], ty[:m], seg, geo, start, cand, cand_d, d2, q)
            for r in range(m):
                j = todo[r]
                x = math.sqrt(d2[r])
                row[j] = x
                # Below the edge by a margin that float32 rounding cannot cross.
                budget[j] = thr[j] * (1.0 - 1e-6) - x
        else:
            nearest_batch(pa, pb, seg, geo, start, cand, cand_d, d2, q)
            for j in range(k):
                _score(i, j, math.sqrt(d2[j]), row, ss, pk, n_off, first, hw)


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
    cand_d, hist, target, thr, cand_off, cand, st, n_off, first,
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
    budget = np.zeros(k)  # polyline, second pass: see _advance_polyline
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
                cand_seg, cand_d, thr, budget, lo, i1, out,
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
    from pipeline.core.geometry import direction_sign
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
    direction_sign(direction)  # validates it; the statistics need only |XTE|, the same either way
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
        seg, start, cand_seg = np.zeros((0, 5)), np.zeros(1, np.int64), np.zeros(0, np.int32)
        cand_d = np.zeros(0)
    else:
        a, b = survey.centreline(direction).segments()
        if len(a) == 0:
            raise ValueError("sweep_lambda: the survey's centreline has no segment")
        seg, grid, start, cand_seg, cand_d, _ = polyline_index(a, b)  # cached per survey
        geo = np.append(grid, hw)
        z0 = np.array([pose0.x, pose0.y], dtype=np.float64)
        psi0 = pose0.psi
        x0 = float(polyline_distance(z0[0], z0[1], seg, geo, start, cand_seg, cand_d))
    t_s = (t_ns - t_ns[0]) * 1e-9
    k95 = int(np.ceil(0.95 * n)) - 1  # nearest rank, as xte_scores
    out = {key: np.empty(k_all) for key in METRIC_KEYS}
    out["on_road_first_lap"] = np.zeros(k_all, bool)
    consts = (cos2_min, z0, psi0, x0, hw, geo, seg, start, cand_seg, cand_d)
    block = isinstance(survey, RoundedRectangle)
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
        no_thr = np.zeros(0)
        _sweep_pass(
            *args, hist, no_target, no_thr, np.zeros(k + 1, np.int64), empty, st, n_off, first
        )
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
        st2, n_off2, first2 = np.zeros((7, k)), np.zeros(k, np.int64), np.zeros(k, np.int64)
        _sweep_pass(*args, hist, target, thr, cand_off, cand, st2, n_off2, first2)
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
