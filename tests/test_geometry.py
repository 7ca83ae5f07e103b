"""Survey centreline and signed cross-track error."""

import numpy as np
import pytest

from pipeline.core.geometry import Polyline, RoundedRectangle


@pytest.mark.parametrize("rc", [0.0, 10.0])
@pytest.mark.parametrize("heading", [0.0, 1.1])
@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_closed_form_matches_polyline(rc, heading, direction):
    """The closed-form XTE equals the brute-force nearest-segment XTE of the centreline."""
    sv = RoundedRectangle(167, 124, 7.3, rc, origin_x=3.0, origin_y=-8.0, heading=heading)
    rng = np.random.default_rng(5)
    a, b = rng.uniform(-30, 200, 5000), rng.uniform(-30, 160, 5000)
    x, y = sv.from_local(a, b)
    brute, _ = sv.centreline(direction, max_step_deg=0.05).cross_track_error(x, y)
    np.testing.assert_allclose(sv.cross_track_error(x, y, direction), brute, atol=1e-5)


def test_known_points_and_signs():
    sv = RoundedRectangle(167, 124, 7.3)  # first side due north from the origin
    # One metre inside the block on the first side: right of travel when clockwise.
    x, y = np.array([80.0]), np.array([1.0])
    assert sv.cross_track_error(x, y, "cw")[0] == pytest.approx(1.0)
    assert sv.cross_track_error(x, y, "ccw")[0] == pytest.approx(-1.0)
    # Outside a sharp corner the distance is to the vertex.
    assert sv.signed_distance(np.array([-3.0]), np.array([-4.0]))[0] == pytest.approx(5.0)
    assert sv.perimeter_m == pytest.approx(2 * (167 + 124))


def test_rounded_perimeter():
    sv = RoundedRectangle(167, 124, 7.3, 10.0)
    assert sv.perimeter_m == pytest.approx(sv.centreline(max_step_deg=0.05).length_m(), rel=1e-7)


def test_open_polyline_sign_and_along_track():
    line = Polyline(np.array([[0.0, 0.0], [100.0, 0.0]]))  # due north
    xte, along = line.cross_track_error(np.array([30.0, 30.0]), np.array([2.0, -2.0]))
    np.testing.assert_allclose(xte, [2.0, -2.0])  # east of a northbound line is its right
    np.testing.assert_allclose(along, [30.0, 30.0])


def test_invalid_rectangle():
    with pytest.raises(ValueError, match="corner_radius_m"):
        RoundedRectangle(10, 10, 2, corner_radius_m=6)


def _brute_xte(points, closed, x, y):
    """Independent reference: signed XTE and along-track distance by measuring every segment
    (numpy, O(points × segments)); ties go to the first segment in travel order (argmin)."""
    p = np.asarray(points, float)
    q = np.vstack([p, p[:1]]) if closed else p
    a, d = q[:-1], q[1:] - q[:-1]
    e = np.column_stack([x, y])[:, None, :] - a[None]
    t = np.clip(np.einsum("nkj,kj->nk", e, d) / np.einsum("kj,kj->k", d, d), 0.0, 1.0)
    f = e - t[..., None] * d
    d2 = np.einsum("nkj,nkj->nk", f, f)
    j = np.argmin(d2, axis=1)
    r = np.arange(j.size)
    side = -d[j, 1] * f[r, j, 0] + d[j, 0] * f[r, j, 1]
    s0 = np.concatenate([[0.0], np.cumsum(np.hypot(*d.T))[:-1]])
    return np.copysign(np.sqrt(d2[r, j]), side), s0[j] + t[r, j] * np.hypot(*d[j].T), d2, j


@pytest.mark.parametrize("closed", [False, True])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_cross_track_error_equals_brute_force(closed, seed):
    """Random wiggly polylines (open and closed): the grid search gives the brute-force signed
    XTE and along-track distance to 1e-9 m, for points near the line, near its vertices, and far
    outside the grid (its margin is 100 m; some points are kilometres away)."""
    rng = np.random.default_rng(seed)
    pts = np.cumsum(rng.normal(0, 6, (80, 2)), axis=0)
    near = pts[rng.integers(0, len(pts), 3000)] + rng.normal(0, 0.3, (3000, 2))
    wide = rng.uniform(pts.min(0) - 30, pts.max(0) + 30, (3000, 2))
    far = rng.normal(0, 1, (500, 2)) * rng.uniform(150, 5000, (500, 1)) + pts.mean(0)
    q = np.vstack([near, wide, far, pts])  # the vertices themselves too
    line = Polyline(pts, closed=closed)
    xte, along = line.cross_track_error(q[:, 0], q[:, 1])
    ref_xte, ref_along, d2, j = _brute_xte(pts, closed, q[:, 0], q[:, 1])
    np.testing.assert_allclose(np.abs(xte), np.abs(ref_xte), rtol=0, atol=1e-9)
    # Where the foot is a vertex shared by two segments both are nearest (to rounding); the
    # sign agrees and so does along-track, except at the closing vertex of a closed line (0 or
    # its length), so along-track is compared modulo the length there. Points equidistant to
    # rounding from two segments that are not neighbours (a medial axis) have either sign.
    n_seg = d2.shape[1]
    gap = d2 - d2[np.arange(j.size), j][:, None]
    k = np.arange(n_seg)[None, :]
    apart = np.abs(k - j[:, None]) % (n_seg - 1 if closed else n_seg + 1) > 1
    ambiguous = np.any(apart & (gap < 1e-9 * (1 + d2.min(axis=1))[:, None]), axis=1)
    assert ambiguous.mean() < 0.01
    np.testing.assert_allclose(xte[~ambiguous], ref_xte[~ambiguous], rtol=0, atol=1e-9)
    dal = np.abs(along - ref_along)[~ambiguous]
    if closed:
        dal = np.minimum(dal, np.abs(dal - line.length_m()))
    assert dal.max() < 1e-9


def test_cross_track_error_sign_and_ties_at_a_vertex():
    """A right-angle right turn: a point beyond the corner vertex is equidistant from both
    segments; the first in travel order wins (along-track = its end), positive right of travel."""
    line = Polyline(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]))  # north, then east
    xte, along = line.cross_track_error(np.array([11.0, 5.0, 3.0]), np.array([-1.0, 1.0, -2.0]))
    np.testing.assert_allclose(xte, [-np.sqrt(2.0), 1.0, -2.0], atol=1e-12)
    np.testing.assert_allclose(along, [10.0, 5.0, 3.0], atol=1e-12)


def test_grid_candidate_lists_are_stably_sorted_by_centre_distance():
    """Each cell's candidates run nearest to the cell's centre first (the query stops at the
    first one whose lower bound exceeds its best), equal distances in segment order: the order
    np.argsort(kind="mergesort") gives, which the build's own merge sort replaces."""
    from pipeline.core.segment_grid import build_grid, seg_d2

    rng = np.random.default_rng(7)
    pts = np.round(np.cumsum(rng.normal(0, 6, (60, 2)), axis=0))  # integer vertices: ties
    seg, grid, start, cand, cand_d = build_grid(pts[:-1], pts[1:], margin_m=10.0, max_cells=4000)
    x0, y0, cell, nx, ny = grid
    checked = ties = 0
    for c in range(int(nx * ny)):
        lo, hi = start[c], start[c + 1]
        i, j = divmod(int(c), int(ny))
        cx, cy = (x0 + i * cell) + 0.5 * cell, (y0 + j * cell) + 0.5 * cell  # as the build
        d = np.array([np.sqrt(seg_d2.py_func(cx, cy, seg, q)) for q in cand[lo:hi]])
        np.testing.assert_array_equal(cand_d[lo:hi], d)
        # the list is (distance, segment index) ascending: a stable sort by distance of the
        # segments in index order
        key = list(zip(d.tolist(), cand[lo:hi].tolist(), strict=True))
        assert key == sorted(key)
        checked += hi - lo
        ties += int(np.sum(np.diff(d) == 0))
    assert checked > 1000 and ties > 0


@pytest.mark.parametrize("n", [0, 1, 15, 16, 17, 33, 500, 1801])
def test_grid_stable_order_is_numpys_stable_argsort(n):
    """The build's merge sort of insertion-sorted runs against np.argsort(kind="stable"), on
    lengths about its run of 16 and on the 1801 candidates of a cell inside a 0.05° fillet
    (where insertion alone was quadratic), with many equal keys."""
    from pipeline.core.segment_grid import _stable_order

    d = np.random.default_rng(n).integers(0, max(n // 4, 1), n).astype(np.float64)
    order, tmp = np.empty(n, np.int64), np.empty(n, np.int64)
    _stable_order(d, order, tmp)
    np.testing.assert_array_equal(order, np.argsort(d, kind="stable"))


def test_grid_over_its_candidate_budget_narrows_its_margin_not_its_answers():
    """A finely drawn block (0.25° arcs) over a small budget: the margin shrinks until the lists
    fit, and every point, on the grid or off it (measured against every segment), gets the
    same nearest segment and squared distance as with the full 100 m margin."""
    from pipeline.core.segment_grid import build_grid, nearest_batch

    pts = RoundedRectangle(167, 124, 7.3, 10.0).centreline("cw", max_step_deg=0.25).points
    a, b = pts, np.roll(pts, -1, axis=0)
    full = build_grid(a, b)
    small = build_grid(a, b, max_candidates=full[3].size // 8)
    assert small[3].size <= full[3].size // 8
    assert small[1][0] > full[1][0] and small[1][1] > full[1][1]  # a narrower margin
    none = build_grid(a, b, max_candidates=0)  # nothing fits: no margin, whatever it holds
    np.testing.assert_allclose(none[1][:2], pts.min(axis=0))
    rng = np.random.default_rng(11)
    x, y = rng.uniform(-150, 320, 20_000), rng.uniform(-150, 280, 20_000)
    answers = []
    for seg, grid, start, cand, cand_d in (full, small, none):
        d2, q = np.empty(x.size), np.empty(x.size, np.int64)
        nearest_batch(x, y, seg, grid, start, cand, cand_d, d2, q)
        answers.append((d2, q))
    for d2, q in answers[1:]:
        np.testing.assert_array_equal(d2, answers[0][0])
        np.testing.assert_array_equal(q, answers[0][1])


def test_boxes_nearest_is_every_segment_measured():
    """Outside the grid, the boxes of consecutive segments give what measuring every segment
    gives: the least (squared distance, index), ties by the lower index (integer vertices and
    integer points, many exact ties), and a lower bound of the second smallest distance."""
    from pipeline.core.segment_grid import (
        BOX_SEGMENTS,
        boxes_nearest,
        chunk_boxes,
        seg_d2,
        segment_table,
    )

    rng = np.random.default_rng(4)
    pts = np.round(np.cumsum(rng.normal(0, 3, (1500, 2)), axis=0))
    keep = np.any(np.diff(pts, axis=0) != 0, axis=1)
    seg = segment_table(pts[:-1][keep], pts[1:][keep])
    boxes = chunk_boxes(seg)
    assert boxes.shape == (-(-seg.shape[0] // BOX_SEGMENTS), 4)
    lb2 = np.empty(boxes.shape[0])
    lo, hi = pts.min(axis=0) - 80, pts.max(axis=0) + 80
    ties = 0
    for x, y in np.round(rng.uniform(lo, hi, (400, 2))):
        d2 = np.array([seg_d2.py_func(x, y, seg, q) for q in range(seg.shape[0])])
        best, bq, sec = boxes_nearest(x, y, seg, boxes, lb2)
        q_min = int(np.flatnonzero(d2 == d2.min())[0])
        assert (best, bq) == (d2.min(), q_min)
        second = np.partition(d2, 1)[1]
        assert sec <= second * (1 + 1e-12) + 1e-12
        ties += int(second == best)
    assert ties > 0
