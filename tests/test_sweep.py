"""The vectorised λ sweep against the single-λ Basic Algorithm scored on its own."""

import numpy as np
import pytest

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores
from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.core.roll import RollDomainError
from pipeline.core.sweep import sweep_lambda
from pipeline.sim.route import block_route
from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_sweep_equals_single_runs(direction):
    survey = RoundedRectangle(167, 124, 7.3, 10.0, origin_x=5.0, origin_y=3.0, heading=0.3)
    route = block_route(
        survey,
        direction,
        laps=1.3,
        start_along_m=40,
        lane_offset_m=0.5,
        corner_radius_m=10,
        transition_m=4,
    )
    truth = simulate_truth(
        route, VehicleParams(), RiderParams(rest_start_s=5, rest_end_s=5), fs_hz=100
    )
    t, u = truth.t_ns, truth.speed
    w = truth.gyro[:, 2] + 0.002  # a gyro bias, so that λ changes the score
    pose0 = Pose2D(truth.x[0], truth.y[0], truth.psi[0])
    lambdas = np.linspace(0.8, 1.6, 9)
    dist = distance_travelled(t, u)
    lap = first_lap_index(dist, survey.perimeter_m)
    # Small tiles, so the carry of yaw and position across chunks and λ blocks is exercised.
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
        block_elements=3000,
        lambda_block=4,
    )
    for i, lam in enumerate(lambdas):
        nav = navigate_basic(t, u, w, pose0, lam=lam)
        ref = xte_scores(
            t, survey.cross_track_error(nav.x, nav.y, direction), dist, survey.half_width_m, lap
        )
        for key, v in ref.items():
            if isinstance(v, float) and np.isnan(v):
                assert np.isnan(m[key][i]), key
            elif isinstance(v, bool):
                assert m[key][i] == v, key
            else:
                assert m[key][i] == pytest.approx(v, rel=2e-5, abs=1e-6), key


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
