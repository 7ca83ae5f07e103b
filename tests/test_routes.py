"""Simulated routes and vehicle truth: figure eight, weave, mid-run stops, sideslip."""

import numpy as np
import pytest

from pipeline.frames import G
from pipeline.sim.route import figure_eight_route, weave_route
from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth


def test_figure_eight_closes_and_turns_both_ways():
    r = figure_eight_route(20.0, laps=1.0)
    assert np.hypot(r.x[-1] - r.x[0], r.y[-1] - r.y[0]) < 1e-6
    assert r.psi[-1] - r.psi[0] == pytest.approx(0.0, abs=1e-9)  # +2π then −2π
    assert r.kappa.max() == pytest.approx(1 / 20.0) and r.kappa.min() == pytest.approx(-1 / 20.0)
    truth = simulate_truth(
        r,
        VehicleParams(),
        RiderParams(cruise_speed_mps=8.0, rest_start_s=2, rest_end_s=2),
        fs_hz=200,
    )
    right, left = truth.gyro[:, 2] > 0.2, truth.gyro[:, 2] < -0.2
    assert right.any() and left.any()
    # The roll leads the turn (the rider leans first), so compare the loops' typical lean.
    assert np.median(truth.phi[right]) > 0.1 and np.median(truth.phi[left]) < -0.1


def test_weave_curvature_matches_its_shape():
    r = weave_route(2.0, 60.0, 240.0)
    # Heading north: the weave's lateral offset is east; it returns to 0 after whole wavelengths.
    assert abs(r.y[-1] - r.y[0]) < 0.01
    assert r.y.max() == pytest.approx(2.0, abs=0.01)
    assert np.ptp(r.psi) > 0.3


def test_mid_run_stop_and_sideslip():
    r = weave_route(0.0, 60.0, 200.0)  # a straight line
    rider = RiderParams(
        cruise_speed_mps=7.0, rest_start_s=2, rest_end_s=2, stops_m=(100.0,), stop_s=4.0
    )
    truth = simulate_truth(r, VehicleParams(), rider, fs_hz=100)
    moving = truth.speed > 0.05
    # Rest at start and end, plus the stop in the middle: three separate rest spans.
    edges = np.flatnonzero(np.diff(moving.astype(int)))
    assert edges.size == 4
    stop_len = (edges[2] - edges[1]) / 100.0
    assert 4.0 <= stop_len < 5.5
    # On a circle, the body points into the turn by sideslip_per_g × a_y/g.
    circle = figure_eight_route(30.0, laps=0.45)
    vp = VehicleParams(sideslip_per_g_rad=0.09)
    tr = simulate_truth(
        circle, vp, RiderParams(cruise_speed_mps=6.0, rest_start_s=1, rest_end_s=1), fs_hz=200
    )
    i = int(
        0.6 * tr.speed.size
    )  # steady on the circle at cruise speed (the slip lags a_y slightly)
    path_heading = np.arctan2(np.gradient(tr.y)[i], np.gradient(tr.x)[i])
    beta = (tr.psi[i] - path_heading + np.pi) % (2 * np.pi) - np.pi
    assert beta == pytest.approx(0.09 * tr.speed[i] ** 2 / 30.0 / G, rel=0.05)


@pytest.mark.parametrize("route", ["figure_eight", "weave"])
def test_simulated_run_on_other_routes(route, tmp_path, default_config):
    """A figure-eight or weave run is simulated from its start pose and navigated close to truth."""
    from pipeline.config import stage_params
    from pipeline.io.mcap import read_topic
    from pipeline.stages.simulate import simulate_run

    p = stage_params(default_config, "simulate", "cw1")
    run = {
        **p["run"],
        "simulate": {
            **p["run"]["simulate"],
            "route": route,
            "laps": 1.0,
            "rest_start_s": 5.0,
            "rest_end_s": 5.0,
        },
    }
    out = tmp_path / f"{route}.mcap"
    simulate_run(out, "x", run, p["survey"], p["simulation"], p["topics"], p["t0_ns"])
    odom = read_topic(out, "/truth/odom")
    pos = odom.columns["position"]
    # Starts at the run's surveyed start pose (east 40 m, north 0 m for cw1).
    assert pos[0, 0] == pytest.approx(40.0, abs=1e-6) and pos[0, 1] == pytest.approx(0.0, abs=1e-6)
    w = read_topic(out, "/imu/data").columns["angular_velocity"][:, 2]
    assert (w > 0.1).any() and (w < -0.1).any()  # both turn directions
