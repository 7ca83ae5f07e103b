"""Issue #27: the fused roll's crossover as a calibrated quantity (``calibration.fit:
fused_crossover``), fitted on the reference's course rate and applied where the fused roll runs
(navigate, outages, the sweep's variants). Checked against constructed cases whose best
crossover is known, not against the code's own output."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.core.calibration import (
    block_labels,
    calibrated_navigate,
    fit_crossover,
    grid_fit,
)
from pipeline.core.roll import roll_fused
from pipeline.frames import G

FS = 100.0
NAV = {
    "lambda": 1.1,
    "max_roll_deg": 60.0,
    "roll_models": ["pendulum", "fused", "fused_kf"],
    "roll_params": {
        "fused": {"base": "pendulum", "crossover_hz": 0.1},
        "fused_kf": {"base": "pendulum", "crossover_hz": 0.1, "bias_time_constant_s": 100.0},
    },
}


def _t(seconds: float) -> np.ndarray:
    return np.arange(int(seconds * FS), dtype=np.int64) * int(1e9 / FS)


def test_a_cost_quadratic_in_log_f_is_fitted_exactly_on_an_uneven_grid():
    """Residuals a(f)·z with a(f) = log(f/f*) make each block's cost a parabola in log f with
    its vertex at f*: the three-point parabola through the least-cost grid point finds f*
    between grid points, and every delete-one-block estimate is f* too (σ ≈ 0)."""
    rng = np.random.default_rng(3)
    grid = np.array([0.01, 0.02, 0.03, 0.05, 0.07, 0.1, 0.15, 0.2, 0.3, 0.5])
    f_true = 0.083
    n = 4000
    rate = rng.normal(0, 0.2, n)
    z = rng.normal(0, 0.05, n)
    yaw = rate + np.log(grid / f_true)[:, None] * z
    labels = np.repeat(np.arange(8), n // 8)
    fit = fit_crossover(yaw, rate, labels, grid)
    assert fit.value == pytest.approx(f_true, rel=1e-9)
    assert fit.sigma is not None and fit.sigma < 1e-9
    assert fit.blocks == 8 and fit.samples == n


def test_grid_fit_matches_the_uniform_grid_parabola_and_refuses_a_sigma_under_3_blocks():
    """On an even grid the vertex is the textbook one, x₁ + h(c₀ − c₂) / (2(c₀ − 2c₁ + c₂));
    with 2 blocks the value is given and its σ is None."""
    grid = np.array([1.0, 1.1, 1.2, 1.3])
    c = np.array([[5.0, 5.0], [2.0, 2.0], [3.0, 3.0], [9.0, 9.0]])
    fit = grid_fit(c, grid, 10)
    c0, c1, c2 = 10.0, 4.0, 6.0
    assert fit.value == pytest.approx(1.1 + 0.1 * (c0 - c2) / (2 * (c0 - 2 * c1 + c2)))
    assert fit.sigma is None and fit.blocks == 2


def _fused_run(model: str, fc_true: float, seconds: float = 240.0):
    """Signals whose roll-rate gyro says the roll lags the pendulum's, and a course rate that
    is Basic's yaw rate ω/cos φ (eq. 3) with the fused roll at ``fc_true``."""
    t = _t(seconds)
    s = t * 1e-9
    u = 7.0 + 0.5 * np.sin(0.05 * s)
    w = 0.35 * np.sin(2 * np.pi * 0.08 * s) + 0.1 * np.sin(2 * np.pi * 0.31 * s)
    phi_p = np.arcsin(NAV["lambda"] * u * w / G)  # eq. 2
    # A roll-rate gyro from a roll 0.4 s behind the pendulum's, with a bias: the two disagree,
    # so the crossover decides the fused roll.
    phi_lag = np.interp(s - 0.4, s, phi_p)
    gyro_x = np.gradient(phi_lag, s) + 0.004
    prm = {**NAV["roll_params"][model], "lam": NAV["lambda"], "crossover_hz": fc_true}
    phi, _ = roll_fused(model, t, u, w, gyro_x, prm, max_roll=np.deg2rad(60))
    return {"t_ns": t, "speed_mps": u, "gyro_z": w, "gyro_x": gyro_x}, w / np.cos(phi)


@pytest.mark.parametrize("model", ["fused", "fused_kf"])
def test_the_stage_fit_recovers_the_crossover_that_made_the_course_rate(model):
    """The calibrate stage's fit over a whole run (the fused roll is a filter over the series,
    not a per-sample function) on its own grid (the default range, which does not hold the
    truth): the crossover that generated the course rate is found within 2 %."""
    from pipeline.stages.calibrate import WINDOW_S, _box, _fit_crossover, crossover_grid

    f_true = 0.04
    sig, yaw_true = _fused_run(model, f_true)
    n = int(WINDOW_S * FS)
    both = np.zeros(sig["t_ns"].size, bool)
    both[1000:-1000] = True
    s = {
        "rate": _box(yaw_true, n),
        "labels": block_labels(sig["t_ns"], both, 5.0),
        "series": [(sig, both)],
    }
    grid = crossover_grid(None)
    assert not np.isclose(grid, f_true, rtol=0.01).any()
    fit = _fit_crossover(s, {}, model, NAV["lambda"], NAV, grid)
    assert fit.value == pytest.approx(f_true, rel=0.02)
    assert fit.sigma is not None and fit.sigma < 0.01


def test_calibrated_navigate_replaces_lambda_and_the_fitted_crossovers_only():
    cal = {
        "applied": True,
        "lambda": {"value": 1.23, "sigma": 0.01},
        "fused_crossover_hz": {"value": 0.042, "sigma": 0.003},
    }
    nav = calibrated_navigate(NAV, cal)
    assert nav["lambda"] == 1.23
    assert nav["roll_params"]["fused"] == {"base": "pendulum", "crossover_hz": 0.042}
    assert nav["roll_params"]["fused_kf"] == NAV["roll_params"]["fused_kf"]
    assert NAV["roll_params"]["fused"]["crossover_hz"] == 0.1  # the config is not mutated
    assert calibrated_navigate(NAV, {**cal, "applied": False}) is NAV
    assert calibrated_navigate(NAV, None) is NAV


def test_navigate_runs_the_fused_roll_at_the_calibrated_crossover(tmp_path):
    """navigate_run with a calibration that fitted the crossover: the fused path's provenance
    carries it, and its heading is the one navigate_basic gives at that crossover."""
    from pipeline.core.navigate import Pose2D, navigate_basic
    from pipeline.io.tables import read_table, write_table
    from pipeline.stages.navigate import navigate_run

    sig, _ = _fused_run("fused", 0.04, 60.0)
    n = sig["t_ns"].size
    cols = {
        **sig,
        "gyro_y": np.zeros(n),
        "stationary": np.zeros(n, bool),
    }
    from pipeline.io.tables import SCHEMAS

    full = {k: cols.get(k, np.zeros(n)) for k in SCHEMAS["signals"].names}
    full["stationary"] = np.zeros(n, bool)
    write_table(tmp_path / "signals.parquet", "signals", full, {})
    write_table(
        tmp_path / "reference.parquet",
        "reference",
        {
            k: np.zeros(0, SCHEMAS["reference"].field(k).type.to_pandas_dtype())
            for k in SCHEMAS["reference"].names
        },
        {},
    )
    cal = {"applied": True, "fused_crossover_hz": {"value": 0.042, "sigma": 0.003}}
    (tmp_path / "cal.json").write_text(json.dumps(cal))
    params = {**NAV, "initial_pose": "survey", "algorithms": ["basic"]}
    run = {"start": {"east_m": 0.0, "north_m": 0.0, "heading_deg": 0.0}}
    out = tmp_path / "basic-fused.parquet"
    navigate_run(
        tmp_path / "signals.parquet",
        tmp_path / "reference.parquet",
        {"basic-fused": out},
        run,
        {},
        params,
        calibration_path=tmp_path / "cal.json",
    )
    path, meta = read_table(out, "path")
    assert meta["provenance"]["crossover_hz"] == pytest.approx(0.042)
    p0 = meta["provenance"]["initial_pose"]
    want = navigate_basic(
        sig["t_ns"],
        sig["speed_mps"],
        sig["gyro_z"],
        Pose2D(p0["x_m"], p0["y_m"], p0["yaw_rad"]),
        lam=NAV["lambda"],
        max_roll=np.deg2rad(60),
        roll="fused",
        roll_params={"base": "pendulum", "crossover_hz": 0.042},
        roll_rate=sig["gyro_x"],
    )
    np.testing.assert_allclose(path["x_m"][-1], want.x[-1], rtol=1e-9)


def test_the_outage_table_runs_the_fused_roll_at_the_calibrated_crossover():
    """outage_table with a calibration that fitted only the crossover: the calibrated fused rows
    are the table of a config whose crossover is that value (no calibration), the uncalibrated
    rows the configured crossover's, and the two differ (the roll-rate gyro disagrees with the
    pendulum, so the crossover moves the path)."""
    from pipeline.stages.outages import outage_table

    sig, _ = _fused_run("fused", 0.04, 120.0)
    t = sig["t_ns"]
    # A reference moving along x at the logged speed (only its windows matter here).
    x = np.cumsum(sig["speed_mps"]) / FS
    ref = {"t_ns": t[::10], "x_m": x[::10], "y_m": np.zeros(t[::10].size)}
    naive = (t, sig["speed_mps"], sig["gyro_z"], sig["gyro_x"])
    params = {"lengths_s": [10.0, 30.0], "every_s": 10.0, "min_speed_mps": 1.5}
    params["variants"] = ["basic-fused"]
    cal = {"applied": True, "fused_crossover_hz": {"value": 0.3, "sigma": 0.01}}
    cols, _ = outage_table(sig, ref, naive, cal, params, NAV)
    nav_03 = {
        **NAV,
        "roll_params": {**NAV["roll_params"], "fused": {"base": "pendulum", "crossover_hz": 0.3}},
    }
    want, _ = outage_table(sig, ref, naive, None, params, nav_03)
    plain, _ = outage_table(sig, ref, naive, None, params, NAV)
    v = np.asarray(cols["variant"])
    err = np.asarray(cols["error_m"])
    assert (v == "basic-fused").sum() > 5
    np.testing.assert_array_equal(
        err[v == "basic-fused"],
        np.asarray(want["error_m"])[np.asarray(want["variant"]) == "basic-fused"],
    )
    np.testing.assert_array_equal(
        err[v == "basic-fused-uncalibrated"],
        np.asarray(plain["error_m"])[np.asarray(plain["variant"]) == "basic-fused"],
    )
    assert not np.array_equal(err[v == "basic-fused"], err[v == "basic-fused-uncalibrated"])


def test_a_fit_at_the_grid_edge_is_a_bound_recorded_not_applied():
    """A cost still falling at the grid's last value: the fit says at_edge, has no ±, and the
    stage records it unapplied with the reason, so navigate keeps the configured value."""
    from pipeline.stages.calibrate import _fit_dict

    grid = np.array([0.01, 0.02, 0.05, 0.1, 0.2])
    cost = np.tile(np.array([5.0, 4.0, 3.0, 2.0, 1.0])[:, None], (1, 6))
    fit = grid_fit(cost, grid, 100, log=True)
    assert fit.at_edge and fit.value == 0.2 and fit.sigma is None
    d = _fit_dict(fit, "window: r", "Hz")
    assert d["applied"] is False and d["at_grid_edge"] and "edge" in d["reason"]
    cal = {"applied": True, "fused_crossover_hz": d, "lambda": {**d, "value": 1.5}}
    assert calibrated_navigate(NAV, cal)["roll_params"]["fused"]["crossover_hz"] == 0.1
    assert calibrated_navigate(NAV, cal)["lambda"] == NAV["lambda"]
