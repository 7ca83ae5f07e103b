"""Exact nearest-segment queries on a polyline through a uniform grid of candidate lists.

Used by the λ sweep's compiled kernel (:mod:`pipeline.core.sweep`, |XTE| only) and by
:meth:`pipeline.core.geometry.Polyline.cross_track_error` (signed XTE and along-track distance).

The index is built once per survey. Each cell of a uniform grid over the segments' bounding box
(plus a margin) lists every segment that can be the nearest one for *some* point of the cell,
found with two bounds that follow from the convexity of the distance to a segment:

* lb(s) — the distance from segment s to the cell square (a lower bound for every point of it);
* ub(s) — the largest distance from the cell's four corners to s (the distance to a convex set
  is a convex function, so its maximum over the square is at a corner: an upper bound for every
  point of the cell).

If s* is nearest to a point P of the cell, lb(s*) ≤ d(P, s*) ≤ min_s ub(s), so the list
{s : lb(s) ≤ min_s ub(s)} never misses it. Lists are built coarse to fine (a fine cell only tests
the list of its coarse cell, a superset of what it needs, by the same argument), nearest to the
cell's centre first; a query measures candidates in that order until the next one's lower bound
d(centre, s) − (half diagonal) exceeds the best distance so far. On the 364-vertex block with
1 m cells a query measures 1.5-3 segments on average along the sweep's paths. Starting each
query from the previous sample's nearest segment (temporal coherence) was measured too: it adds
one evaluation per query and saves none (the first candidate is already that segment), so the
queries are independent. What does pay along a path is skipping the query while the previous
nearest segment is certified to stay the nearest (the λ sweep, :mod:`pipeline.core.sweep`).

The nearest segment is the minimum of (computed squared distance, segment index) in
lexicographic order: on an exact tie the lower index wins, wherever the search started. Outside
the grid the segments are measured box by box (:func:`boxes_nearest`: boxes of 32 consecutive
segments, the nearest box first, a box farther than the best so far skipped; the same rule).
Bounds carry a relative slack of 1e-9 (plus 1e-9 m; a box's, 1 mm² more), far above the
rounding of the distances, so rounding never prunes the true minimum.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from pipeline.jit import numba

_REL = 1e-9  # slack of the pruning bounds (relative, and the same in metres)
COARSE = 16  # fine cells per coarse cell side in the build


@numba.njit(inline="always")
def seg_d2(px, py, seg, q):
    """Squared distance from (px, py) to segment q of ``seg`` rows (ax, ay, dx, dy, 1/|d|²)."""
    dx = seg[q, 2]
    dy = seg[q, 3]
    ex = px - seg[q, 0]
    ey = py - seg[q, 1]
    t = min(max((ex * dx + ey * dy) * seg[q, 4], 0.0), 1.0)
    fx = ex - t * dx
    fy = ey - t * dy
    return fx * fx + fy * fy


@numba.njit(inline="always")
def cell_of(px, py, grid):
    """Index of the grid cell holding (px, py), or −1 outside the grid (or for NaN)."""
    fx = (px - grid[0]) / grid[2]
    fy = (py - grid[1]) / grid[2]
    if fx >= 0.0 and fy >= 0.0 and fx < grid[3] and fy < grid[4]:
        return int(fx) * int(grid[4]) + int(fy)
    return -1


@numba.njit(cache=True, nogil=True)
def nearest_batch(px, py, seg, grid, start, cand, cand_d, d2_out, q_out):
    """(squared distance, index) of the segment nearest to each point (px[i], py[i]), into
    ``d2_out``/``q_out``; index ``len(seg)`` for a NaN point.

    One call handles a batch: a compiled function that takes arrays pays their reference
    counting per call (two atomic operations per array, about 100 ns for these nine; numba's
    pruning cannot remove them across the candidate loop, even inlined), so callers pass whole
    arrays of points. The λ sweep's kernel writes the same search out in its loop instead, and
    runs it only where its nearest-segment certificate runs out (:mod:`pipeline.core.sweep`)."""
    rho = grid[2] * (0.5 * math.sqrt(2.0)) * (1.0 + _REL) + _REL
    n_seg = seg.shape[0]
    boxes = np.empty((0, 4))  # for points outside the grid, made on the first
    lb2 = np.empty(0)
    for i in range(px.shape[0]):
        x = px[i]
        y = py[i]
        best = np.inf
        bq = n_seg
        c = cell_of(x, y, grid)
        if c >= 0:
            for m in range(start[c], start[c + 1]):
                bound = cand_d[m] - rho
                if bound > 0.0 and bound * bound > best * (1.0 + 4.0 * _REL):
                    break  # this and every later candidate are farther than the best
                q = cand[m]
                d2 = seg_d2(x, y, seg, q)
                if d2 < best or (d2 == best and q < bq):
                    best = d2
                    bq = q
        else:
            if boxes.shape[0] == 0:
                boxes = chunk_boxes(seg)
                lb2 = np.empty(boxes.shape[0])
            best, bq, _ = boxes_nearest(x, y, seg, boxes, lb2)
        d2_out[i] = best
        q_out[i] = bq


@numba.njit(inline="always")
def _point_box_d2(px, py, x0, y0, x1, y1):
    dx = max(x0 - px, 0.0, px - x1)
    dy = max(y0 - py, 0.0, py - y1)
    return dx * dx + dy * dy


#: Consecutive segments per box of :func:`chunk_boxes`.
BOX_SEGMENTS = 32
#: Absolute slack [m²] of a box's lower bound against computed squared distances: their
#: rounding is about 1e-16 of the squared coordinates' differences, far below 1 mm².
_BOX_ABS2 = 1e-6


@numba.njit(cache=True, nogil=True)
def chunk_boxes(seg):
    """Bounding boxes (x0, y0, x1, y1) of each run of :data:`BOX_SEGMENTS` consecutive segments:
    a polyline's consecutive segments are neighbours, so the boxes are small."""
    n = seg.shape[0]
    nb = (n + BOX_SEGMENTS - 1) // BOX_SEGMENTS
    boxes = np.empty((nb, 4))
    for b in range(nb):
        x0 = np.inf
        y0 = np.inf
        x1 = -np.inf
        y1 = -np.inf
        for q in range(b * BOX_SEGMENTS, min((b + 1) * BOX_SEGMENTS, n)):
            ax, ay = seg[q, 0], seg[q, 1]
            bx, by = ax + seg[q, 2], ay + seg[q, 3]
            x0 = min(x0, ax, bx)
            y0 = min(y0, ay, by)
            x1 = max(x1, ax, bx)
            y1 = max(y1, ay, by)
        boxes[b, 0] = x0
        boxes[b, 1] = y0
        boxes[b, 2] = x1
        boxes[b, 3] = y1
    return boxes


@numba.njit(cache=True, nogil=True)
def boxes_nearest(px, py, seg, boxes, lb2):
    """(squared distance, index) of the segment nearest to (px, py), and a lower bound of the
    second smallest squared distance, by the boxes of :func:`chunk_boxes` (``lb2`` scratch of
    their number): for a point outside the grid, instead of measuring every segment.

    The box nearest to the point is measured first, then every box not farther than the best
    so far (with slack); a box left out holds no segment as near, so the answer, ties by the
    lower index included, is the one measuring every segment gives.
    """
    nb = boxes.shape[0]
    n = seg.shape[0]
    tie = 1.0 + 4.0 * _REL
    first = 0
    for b in range(nb):
        lb2[b] = _point_box_d2(px, py, boxes[b, 0], boxes[b, 1], boxes[b, 2], boxes[b, 3])
        if lb2[b] < lb2[first]:
            first = b
    best = np.inf
    sec = np.inf
    bq = n
    for k in range(-1, nb):
        b = first if k < 0 else k
        if k >= 0 and b == first:
            continue
        if lb2[b] > best * tie + _BOX_ABS2:
            sec = min(sec, (lb2[b] - _BOX_ABS2) / tie)
            continue
        for q in range(b * BOX_SEGMENTS, min((b + 1) * BOX_SEGMENTS, n)):
            d2 = seg_d2(px, py, seg, q)
            if d2 < best or (d2 == best and q < bq):
                sec = min(sec, best)
                best = d2
                bq = q
            else:
                sec = min(sec, d2)
    return best, bq, sec


@numba.njit(inline="always")
def _crosses_box(ax, ay, dx, dy, x0, y0, x1, y1):
    """Whether segment a → a + d meets the box (Liang–Barsky clipping of t ∈ [0, 1])."""
    t0 = 0.0
    t1 = 1.0
    for p, r in ((-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)):
        if p == 0.0:
            if r < 0.0:
                return False
        else:
            u = r / p
            if p < 0.0:
                t0 = max(t0, u)
            else:
                t1 = min(t1, u)
    return t0 <= t1


@numba.njit(inline="always")
def _box_bounds(seg, q, x0, y0, x1, y1):
    """(lb², ub²) of segment q over the box: squared min and max distance from its points."""
    ax, ay, dx, dy = seg[q, 0], seg[q, 1], seg[q, 2], seg[q, 3]
    ub = max(
        seg_d2(x0, y0, seg, q), seg_d2(x0, y1, seg, q), seg_d2(x1, y0, seg, q),
        seg_d2(x1, y1, seg, q),
    )  # fmt: skip
    if _crosses_box(ax, ay, dx, dy, x0, y0, x1, y1):
        return 0.0, ub
    # Disjoint convex sets: the minimum distance is from a vertex of one to the other.
    lb = min(
        _point_box_d2(ax, ay, x0, y0, x1, y1), _point_box_d2(ax + dx, ay + dy, x0, y0, x1, y1),
        seg_d2(x0, y0, seg, q), seg_d2(x0, y1, seg, q), seg_d2(x1, y0, seg, q),
        seg_d2(x1, y1, seg, q),
    )  # fmt: skip
    return lb, ub


@numba.njit(cache=True, nogil=True)
def _prune(seg, subset, x0, y0, x1, y1, lb, out):
    """Segments of ``subset`` that can be nearest to a point of the box, into ``out``; count."""
    ub_min = np.inf
    for m in range(subset.size):
        lb[m], ub = _box_bounds(seg, subset[m], x0, y0, x1, y1)
        ub_min = min(ub_min, ub)
    lim = math.sqrt(ub_min) * (1.0 + _REL) + _REL
    n = 0
    for m in range(subset.size):
        if math.sqrt(lb[m]) <= lim:
            out[n] = subset[m]
            n += 1
    return n


_RUN = 16  # insertion-sorted run length of _stable_order's merge sort


@numba.njit
def _stable_order(d, order, tmp):
    """``order`` = np.argsort(d, kind="mergesort") (stable: equal values keep index order).

    A bottom-up merge sort of insertion-sorted runs of :data:`_RUN`: most lists are short (22
    candidates on average on the 364-vertex block), but a fine polyline's cells near a fillet's
    centre list every segment of its arc (1800 on a 0.05° arc), where insertion alone is
    quadratic. Written out because numba's own mergesort took 2.4 s to compile on a fresh clone,
    in every job that builds a grid first. ``tmp`` is scratch of at least ``d.size``.
    """
    n = d.size
    for m in range(n):
        order[m] = m
    for lo in range(0, n, _RUN):
        hi = min(lo + _RUN, n)
        for m in range(lo + 1, hi):
            key = order[m]
            dk = d[key]
            j = m - 1
            while j >= lo and d[order[j]] > dk:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = key
    width = _RUN
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i = lo
            j = mid
            for k in range(lo, hi):
                # the left run's element first on a tie: stable
                if i < mid and (j >= hi or d[order[i]] <= d[order[j]]):
                    tmp[k] = order[i]
                    i += 1
                else:
                    tmp[k] = order[j]
                    j += 1
        for m in range(n):
            order[m] = tmp[m]
        width *= 2


@numba.njit(cache=True, nogil=True)
def _build(seg, x0, y0, cell, nx, ny, limit):
    """CSR candidate lists (start, cand, cand_d, True) of the nx × ny grid, cell (i, j) =
    i·ny + j; (empty arrays, False) as soon as the lists would hold more than ``limit``
    candidates (``limit`` < 0: no limit)."""
    n_seg = seg.shape[0]
    eps = cell * _REL + _REL  # cells are tested slightly enlarged: a point's cell is rounded
    lb = np.empty(n_seg)
    buf = np.empty(n_seg, np.int64)
    sub = np.empty(n_seg, np.int64)
    scratch = np.empty(n_seg, np.int64)
    every = np.arange(n_seg)
    start = np.zeros(nx * ny + 1, np.int64)
    cap = 4 * nx * ny + n_seg
    cand = np.empty(cap, np.int32)
    cand_d = np.empty(cap)
    counts = np.zeros(nx * ny, np.int64)
    offs = np.zeros(nx * ny, np.int64)
    total = 0
    big = COARSE * cell
    for ci in range(0, nx, COARSE):
        for cj in range(0, ny, COARSE):
            bx0 = x0 + ci * cell - eps
            by0 = y0 + cj * cell - eps
            ns = _prune(seg, every, bx0, by0, bx0 + big + 2 * eps, by0 + big + 2 * eps, lb, sub)
            coarse = np.empty(ns, np.int64)
            for m in range(ns):
                coarse[m] = sub[m]
            for i in range(ci, min(ci + COARSE, nx)):
                for j in range(cj, min(cj + COARSE, ny)):
                    fx0 = x0 + i * cell
                    fy0 = y0 + j * cell
                    n = _prune(
                        seg, coarse, fx0 - eps, fy0 - eps, fx0 + cell + eps, fy0 + cell + eps,
                        lb, buf,
                    )  # fmt: skip
                    if limit >= 0 and total + n > limit:
                        return start, np.empty(0, np.int32), np.empty(0), False
                    if total + n > cap:
                        cap = 2 * (total + n)
                        if limit >= 0:
                            cap = min(cap, limit)
                        grown = np.empty(cap, np.int32)
                        grown_d = np.empty(cap)
                        for m in range(total):
                            grown[m] = cand[m]
                            grown_d[m] = cand_d[m]
                        cand = grown
                        cand_d = grown_d
                    cx = fx0 + 0.5 * cell
                    cy = fy0 + 0.5 * cell
                    d = np.empty(n)
                    for m in range(n):
                        d[m] = math.sqrt(seg_d2(cx, cy, seg, buf[m]))
                    order = np.empty(n, np.int64)
                    _stable_order(d, order, scratch)  # index order on ties
                    for m in range(n):
                        cand[total + m] = buf[order[m]]
                        cand_d[total + m] = d[order[m]]
                    c = i * ny + j
                    offs[c] = total
                    counts[c] = n
                    total += n
    # The lists were written in coarse-block order: lay them out in cell order.
    out = np.empty(total, np.int32)
    out_d = np.empty(total)
    m = 0
    for c in range(nx * ny):
        start[c] = m
        for r in range(offs[c], offs[c] + counts[c]):
            out[m] = cand[r]
            out_d[m] = cand_d[r]
            m += 1
    start[nx * ny] = m
    return start, out, out_d, True


def segment_table(a: NDArray, b: NDArray) -> NDArray[np.float64]:
    """Rows (ax, ay, dx, dy, 1/|d|²) of the segments a → b (each (S, 2))."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    d = b - a
    inv_l2 = 1.0 / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    return np.ascontiguousarray(np.column_stack([a, d, inv_l2]))


#: Candidates a grid may hold (about 12 B each, and up to three times that while it is built):
#: 4 M ≈ 48 MB. The 364-vertex block holds 2.6 M with its 100 m margin.
MAX_CANDIDATES = 4_000_000


def build_grid(
    a: NDArray,
    b: NDArray,
    margin_m: float = 100.0,
    max_cells: int = 400_000,
    min_cell_m: float = 1.0,
    max_candidates: int = MAX_CANDIDATES,
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray]:
    """Segments a → b and their grid over the bounding box plus a margin:
    (seg, grid, start, cand, cand_d), grid = (x0, y0, cell, nx, ny).

    Cells are at least ``min_cell_m`` and as small as ``max_cells`` allows: on the 364-vertex
    block 1 m cells give 119 k cells and 22 candidates per cell on average (the long lists are
    far outside the corners, where the 1° arcs are nearly equidistant; paths rarely go there),
    about 30 MB, built in about 0.2 s (benchmarks/bench_sweep.py prints it).

    The margin is ``margin_m`` unless the lists would then hold more than ``max_candidates``:
    a finely drawn survey's arcs give far longer lists (the block drawn at 0.05°, 7204
    vertices, holds 49 M candidates, 590 MB, with a 100 m margin; 6 M with 30 m). The margin is
    then halved until they fit, down to none, and a grid with no margin is kept whatever it
    holds. The answers do not change with the margin (a point outside the grid is measured by
    :func:`boxes_nearest`, by the same rule), only the time a query far from the line takes
    (``benchmarks/bench_dense_survey.py``).
    """
    seg = segment_table(a, b)
    pts = np.vstack([seg[:, :2], seg[:, :2] + seg[:, 2:4]])
    margins = [margin_m / 2.0**k for k in range(5)] + [0.0]
    for k, margin in enumerate(margins):
        lo = pts.min(axis=0) - margin
        hi = pts.max(axis=0) + margin
        ext = hi - lo
        cell = max(float(min_cell_m), float(np.sqrt(ext[0] * ext[1] / max_cells)))
        nx, ny = (max(1, int(np.ceil(e / cell))) for e in ext)
        limit = -1 if k == len(margins) - 1 else int(max_candidates)
        start, cand, cand_d, fits = _build(seg, float(lo[0]), float(lo[1]), cell, nx, ny, limit)
        if fits:
            break
    return seg, np.array([lo[0], lo[1], cell, nx, ny], np.float64), start, cand, cand_d


@lru_cache(maxsize=8)
def _cached_index(key: bytes, n: int):
    ab = np.frombuffer(key, np.float64).reshape(2, n, 2)
    seg, grid, start, cand, cand_d = build_grid(ab[0], ab[1])
    s0 = np.concatenate([[0.0], np.cumsum(np.hypot(*(ab[1] - ab[0]).T))[:-1]])
    for arr in (seg, grid, start, cand, cand_d, s0):
        arr.flags.writeable = False  # shared by every caller of the cache
    return seg, grid, start, cand, cand_d, s0


def polyline_index(
    a: NDArray, b: NDArray
) -> tuple[NDArray, NDArray, NDArray, NDArray, NDArray, NDArray]:
    """The grid of segments a → b (:func:`build_grid`), built once per distinct polyline (an
    LRU cache keyed by the vertices' bytes; a stage scores every path of a run against one
    survey): (seg, grid, start, cand, cand_d, s0), s0 the along-track distance of each
    segment's start (the cumulative sum of the segment lengths)."""
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    if a.shape != b.shape or a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"polyline_index: segments need (S, 2) ends, got {a.shape}, {b.shape}")
    return _cached_index(np.ascontiguousarray([a, b]).tobytes(), a.shape[0])


@numba.njit(cache=True, nogil=True)
def signed_xte(px, py, seg, grid, start, cand, cand_d, s0, xte, along):
    """Signed XTE (positive right of travel: along the right-hand normal (−dy, dx) of the
    nearest segment) and along-track distance of the foot for each point; NaN for a NaN point."""
    n = px.shape[0]
    d2 = np.empty(n)
    qs = np.empty(n, np.int64)
    nearest_batch(px, py, seg, grid, start, cand, cand_d, d2, qs)
    for i in range(n):
        q = qs[i]
        if q >= seg.shape[0]:  # NaN input: no segment compares nearer
            xte[i] = np.nan
            along[i] = np.nan
            continue
        dx, dy = seg[q, 2], seg[q, 3]
        ex = px[i] - seg[q, 0]
        ey = py[i] - seg[q, 1]
        t = min(max((ex * dx + ey * dy) * seg[q, 4], 0.0), 1.0)
        fx = ex - t * dx
        fy = ey - t * dy
        side = -dy * fx + dx * fy
        xte[i] = math.copysign(math.sqrt(d2[i]), side)
        along[i] = s0[q] + t * math.sqrt(dx * dx + dy * dy)
