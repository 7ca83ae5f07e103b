"""The vectorised λ sweep against the single-λ Basic Algorithm scored on its own."""

import numpy as np
import pytest

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores
from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.core.roll import RollDomainError
from pipeline.core.sweep import METRIC_KEYS, sweep_lambda
from pipeline.sim.route import block_route
from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth


def _block_run(direction: str, laps: float, rider: RiderParams, bias: float):
    """The campaign block driven ``laps`` times at 100 Hz, with a gyro bias so λ moves the score:
    (block, t, u, w, initial pose)."""
    block = RoundedRectangle(167, 124, 7.3, 10.0, origin_x=5.0, origin_y=3.0, heading=0.3)
    route = block_route(
        block,
        direction,
        laps=laps,
        start_along_m=40,
        lane_offset_m=0.5,
        corner_radius_m=10,
        transition_m=4,
    )
    truth = simulate_truth(route, VehicleParams(), rider, fs_hz=100)
    pose0 = Pose2D(truth.x[0], truth.y[0], truth.psi[0])
    return block, truth.t_ns, truth.speed, truth.gyro[:, 2] + bias, pose0


def _assert_scores_equal(sweep: dict, i: int, ref: dict, lam: float) -> None:
    """Row ``i`` of the sweep's scores against one single-λ run's :func:`xte_scores`."""
    for key, v in ref.items():
        if isinstance(v, float) and np.isnan(v):
            assert np.isnan(sweep[key][i]), key
        elif isinstance(v, bool):
            assert sweep[key][i] == v, key
        else:
            assert sweep[key][i] == pytest.approx(v, rel=1e-8, abs=1e-9), (key, lam)


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_sweep_equals_single_runs(direction):
    rider = RiderParams(rest_start_s=5, rest_end_s=5)
    survey, t, u, w, pose0 = _block_run(direction, 1.3, rider, bias=0.002)
    lambdas = np.linspace(0.8, 1.6, 9)
    dist = distance_travelled(t, u)
    lap = first_lap_index(dist, survey.perimeter_m)
    # Small λ blocks (4, 4, 1: full SIMD lanes and the scalar remainder) and 13 000 samples (chunks).
    m = sweep_lambda(
        t,
        u,
        w,
        pose0,
        lambdas,
        survey,
        direction,
        dist,
        lap,
        max_roll=np.deg2rad(60),
        lambda_block=4,
    )
    for i, lam in enumerate(lambdas):
        nav = navigate_basic(t, u, w, pose0, lam=lam)
        ref = xte_scores(
            t, survey.cross_track_error(nav.x, nav.y, direction), dist, survey.half_width_m, lap
        )
        _assert_scores_equal(m, i, ref, lam)


def test_sweep_domain_error():
    t = (np.arange(100) * 1e7).astype(np.int64)
    survey = RoundedRectangle(167, 124, 7.3)
    with pytest.raises(RollDomainError, match="sample 0"):
        sweep_lambda(
            t,
            np.full(100, 20.0),
            np.full(100, 0.6),
            Pose2D(0, 0, 0),
            np.array([1.0]),
            survey,
            "cw",
            np.arange(100.0),
            None,
            max_roll=None,
        )


def test_sweep_standing_still_scores_the_start_pose():
    """u = 0: every λ's path stays at the start, so every |XTE| equals its distance (ties in the
    p95 selection), and a start off the road is an exit at t = 0."""
    n = 5000
    t = (np.arange(n) * 1e7).astype(np.int64)
    survey = RoundedRectangle(167, 124, 7.3, 10.0)
    a0, b0 = 40.0, -12.0  # 12 m outside the first side
    x, y = survey.from_local(np.array(a0), np.array(b0))
    m = sweep_lambda(
        t,
        np.zeros(n),
        np.full(n, 0.3),
        Pose2D(float(x), float(y), 0.0),
        np.array([0.9, 1.1, 1.3]),
        survey,
        "cw",
        np.zeros(n),
        None,
        max_roll=np.deg2rad(60),
        lambda_block=2,
    )
    for key in ("xte_rms_m", "xte_p95_m", "xte_max_m"):
        np.testing.assert_allclose(m[key], 12.0, rtol=1e-12)
    np.testing.assert_array_equal(m["on_road_fraction"], 0.0)
    np.testing.assert_array_equal(m["time_to_leave_road_s"], 0.0)


def test_sweep_p95_is_the_nearest_rank_of_the_scored_path():
    """A path that crosses the road edge many times: the 95th percentile from the two-pass
    histogram selection equals np.partition of the single-λ path's |XTE|."""
    n = 20_000
    t = (np.arange(n) * 1e7).astype(np.int64)
    survey = RoundedRectangle(167, 124, 7.3, 10.0)
    rng = np.random.default_rng(3)
    w = 0.4 * np.sin(np.arange(n) * 2e-3) + 0.02 * rng.standard_normal(n)
    u = np.full(n, 6.0)
    x, y = survey.from_local(np.array(30.0), np.array(0.5))
    pose0 = Pose2D(float(x), float(y), survey.heading)
    lambdas = np.array([0.7, 1.0, 1.4])
    dist = np.arange(n) * 0.06
    m = sweep_lambda(t, u, w, pose0, lambdas, survey, "cw", dist, None, max_roll=np.deg2rad(60))
    k95 = int(np.ceil(0.95 * n)) - 1
    for i, lam in enumerate(lambdas):
        nav = navigate_basic(t, u, w, pose0, lam=lam)
        a = np.abs(survey.cross_track_error(nav.x, nav.y, "cw"))
        assert m["xte_p95_m"][i] == pytest.approx(np.partition(a, k95)[k95], rel=1e-9)
        assert m["xte_max_m"][i] == pytest.approx(a.max(), rel=1e-9)


class _LineSurvey:
    """A survey given only as a centreline polyline (the interface of a surveyed file)."""

    def __init__(self, line, half_width_m):
        self._line, self.half_width_m = line, half_width_m

    def centreline(self, direction):
        return self._line


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_sweep_on_a_polyline_equals_single_runs(direction):
    """A surveyed polyline (the block's centreline as 1° arcs): the compiled sweep's scores equal
    navigate_basic + Polyline.cross_track_error for each λ."""
    block, t, u, w, pose0 = _block_run(direction, 1.2, RiderParams(), bias=0.004)
    line = block.centreline(direction)
    survey = _LineSurvey(line, block.half_width_m)
    lambdas = np.array([0.6, 1.0, 1.2, 1.7])  # 0.6 and 1.7 wander tens of metres off
    dist = distance_travelled(t, u)
    lap = first_lap_index(dist, line.length_m())
    m = sweep_lambda(t, u, w, pose0, lambdas, survey, direction, dist, lap, max_roll=1.0)
    for i, lam in enumerate(lambdas):
        nav = navigate_basic(t, u, w, pose0, lam=lam, max_roll=1.0)
        ref = xte_scores(t, line.cross_track_error(nav.x, nav.y)[0], dist, block.half_width_m, lap)
        _assert_scores_equal(m, i, ref, lam)


def test_polyline_distance_is_exact_inside_and_outside_the_grid():
    """Grid candidates never miss the nearest segment: against brute force on points near the
    line, across cell borders, and far outside the grid (where every segment is measured)."""
    from pipeline.core.sweep import polyline_distance, polyline_grid

    rng = np.random.default_rng(7)
    pts = np.cumsum(rng.normal(0, 8, (60, 2)), axis=0)  # a wiggly open line
    seg, grid, start, cand, cand_d = polyline_grid(pts[:-1], pts[1:], margin_m=20.0, max_cells=5000)
    lo, hi = pts.min(axis=0) - 60, pts.max(axis=0) + 60
    q = rng.uniform(lo, hi, (4000, 2))
    a, d = pts[:-1], pts[1:] - pts[:-1]
    e = q[:, None, :] - a[None]
    tt = np.clip(np.einsum("nkj,kj->nk", e, d) / np.einsum("kj,kj->k", d, d), 0, 1)
    brute = np.sqrt((np.linalg.norm(e - tt[..., None] * d, axis=2) ** 2).min(axis=1))
    got = np.array([polyline_distance(x, y, seg, grid, start, cand, cand_d) for x, y in q])
    np.testing.assert_allclose(got, brute, rtol=1e-12, atol=1e-12)
    assert (cand.size / (start.size - 1)) < len(pts) / 4  # the grid does prune


def _brute_distance(x, y, line):
    """Distance from each point to the nearest segment of ``line``, every segment measured."""
    a, b = line.segments()
    d = b - a
    e = np.stack([x, y], axis=1)[:, None, :] - a[None]
    tt = np.clip(np.einsum("nkj,kj->nk", e, d) / np.einsum("kj,kj->k", d, d), 0, 1)
    return np.linalg.norm(e - tt[..., None] * d, axis=2).min(axis=1)


def test_sweep_on_a_polyline_leaving_its_grid_equals_brute_force():
    """Paths that run far beyond the grid (every segment measured there) and back across it,
    past a fan of short segments nearly equidistant from its centre (where the nearest segment
    changes at almost every sample): scores equal xte_scores of the brute-force distance of each
    single-λ path. Rounding-level agreement, so no nearest segment is missed anywhere."""
    from pipeline.core.geometry import Polyline

    ang = np.deg2rad(np.arange(0, 181, 2.0))
    fan = np.column_stack([20 + 15 * np.sin(ang), 15 * np.cos(ang)])  # a half circle, 2° arcs
    pts = np.vstack([[[-30.0, 15.0], [0.0, 15.0]], fan, [[0.0, -15.0], [-30.0, -15.0]]])
    line = Polyline(pts)
    survey = _LineSurvey(line, 3.0)
    n = 6000
    t = (np.arange(n) * 2e7).astype(np.int64)  # 50 Hz, 120 s
    rng = np.random.default_rng(11)
    u = np.full(n, 12.0)
    w = 0.05 + 0.02 * np.sin(np.arange(n) * 1e-3) + 1e-3 * rng.standard_normal(n)
    pose0 = Pose2D(-25.0, 14.0, 0.0)
    lambdas = np.array([0.5, 0.9, 1.0, 1.3, 2.0])
    dist = distance_travelled(t, u)
    m = sweep_lambda(t, u, w, pose0, lambdas, survey, "cw", dist, 100, max_roll=1.2)
    far_out = False
    for i, lam in enumerate(lambdas):
        nav = navigate_basic(t, u, w, pose0, lam=lam, max_roll=1.2)
        xte = _brute_distance(nav.x, nav.y, line)
        far_out |= xte.max() > 150.0  # beyond the grid's 100 m margin
        ref = xte_scores(t, xte, dist, survey.half_width_m, 100)
        _assert_scores_equal(m, i, ref, lam)
    assert far_out


@pytest.mark.parametrize("polyline", [False, True])
def test_sweep_one_pass_equals_two_passes(polyline, monkeypatch):
    """The one-pass selection (|XTE| kept) and the two-pass histogram it falls back to when the
    buffer does not fit (forced by a tiny ``keep_bytes``) give identical scores, and the one pass
    also with a block shrunk to fit the buffer."""
    import pipeline.core.sweep as sweep_module

    block, t, u, w, pose0 = _block_run("cw", 1.1, RiderParams(), bias=0.003)
    survey = _LineSurvey(block.centreline("cw"), block.half_width_m) if polyline else block
    lambdas = np.linspace(0.7, 1.5, 11)
    dist = distance_travelled(t, u)
    n = t.size

    def run(keep_bytes, lambda_block=8):
        return sweep_lambda(
            t, u, w, pose0, lambdas, survey, "cw", dist, None, max_roll=1.0,
            lambda_block=lambda_block, keep_bytes=keep_bytes,
        )  # fmt: skip

    one = run(8 * n * 8)  # blocks of 8 and 3, kept
    two = run(8 * n * 7)  # 7 λ fit, under the block asked for: two passes of 8 and 3
    monkeypatch.setattr(sweep_module, "MIN_KEEP_BLOCK", 4)
    shrunk = run(8 * n * 9, lambda_block=32)  # 11 λ do not fit: one pass in blocks of 9 and 2
    for key in METRIC_KEYS:
        np.testing.assert_array_equal(one[key], two[key], err_msg=key)
        np.testing.assert_array_equal(one[key], shrunk[key], err_msg=key)
    assert np.unique(one["xte_p95_m"]).size == lambdas.size  # λ moves the percentile
