"""The λ(u, ω) table (core and stage) and the tyre geometry's λ against analytic cases."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.optimize import brentq

from pipeline.campaign import survey_from_config, tyre_lambda
from pipeline.core.lambda_table import fit_lambda_table, fit_lambda_yaw, turning
from pipeline.io.tables import write_table

G = 9.80665
U_EDGES = np.array([3.0, 6.0, 9.0])
W_EDGES = np.array([0.0, 0.4, 1.0])


def _psi_dot(lam: np.ndarray | float, u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """The yaw rate eqs. 2–3 give, written out here: ψ̇ = ω / cos(asin(λuω/g))."""
    return w / np.cos(np.arcsin(lam * u * w / G))


def _samples(n: int = 20_000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.uniform(3.0, 9.0, n)
    w = rng.uniform(0.05, 0.95, n) * rng.choice([-1.0, 1.0], n)
    return u, w


def test_table_recovers_a_known_lambda_per_bin() -> None:
    u, w = _samples()
    truth = np.array([[1.05, 1.20], [0.95, 1.10]])  # λ(u bin, |ω| bin)
    iu = np.searchsorted(U_EDGES, u, side="right") - 1
    iw = np.searchsorted(W_EDGES, np.abs(w), side="right") - 1
    lam = truth[iu, iw]
    ok = np.abs(lam * u * w / G) < 0.95  # keep eq. 2 in its domain
    u, w, lam = u[ok], w[ok], lam[ok]
    tb = fit_lambda_table(u, w, _psi_dot(lam, u, w), U_EDGES, W_EDGES, min_count=50)
    np.testing.assert_allclose(tb.values, truth, atol=1e-5)
    np.testing.assert_allclose(tb.lookup(u, w), lam, atol=1e-5)


def test_constant_world_gives_a_flat_table_equal_to_the_constant_fit() -> None:
    u, w = _samples(seed=1)
    lam0 = 1.17
    ok = np.abs(lam0 * u * w / G) < 0.95
    u, w = u[ok], w[ok]
    pd = _psi_dot(lam0, u, w)
    tb = fit_lambda_table(u, w, pd, U_EDGES, W_EDGES, min_count=50)
    assert tb.fallback == pytest.approx(lam0, abs=1e-6)
    assert fit_lambda_yaw(u, w, pd) == pytest.approx(lam0, abs=1e-6)
    np.testing.assert_allclose(tb.values, lam0, atol=1e-5)


def test_gentle_samples_do_not_enter_the_fit() -> None:
    """Samples with |uω/g| below min_c are ignored, however wrong their yaw rate."""
    u, w = _samples(seed=2)
    lam0 = 1.1
    ok = np.abs(lam0 * u * w / G) < 0.95
    u, w = u[ok], w[ok]
    pd = _psi_dot(lam0, u, w)
    gentle = ~turning(u, w, 0.15)
    assert gentle.any() and (~gentle).any()
    pd[gentle] *= 3.0  # nonsense where the turn is gentle
    tb = fit_lambda_table(u, w, pd, U_EDGES, W_EDGES, min_count=50, min_c=0.15)
    assert tb.fallback == pytest.approx(lam0, abs=1e-6)


def test_sparse_bin_falls_back_to_the_constant() -> None:
    u, w = _samples(seed=3)
    ok = np.abs(1.2 * u * w / G) < 0.95
    u, w = u[ok], w[ok]
    keep = ~((u >= 6.0) & (np.abs(w) >= 0.4)) | (np.arange(u.size) % 200 == 0)  # thin one bin
    u, w = u[keep], w[keep]
    lam = np.where(u < 6.0, 1.0, 1.2)
    tb = fit_lambda_table(u, w, _psi_dot(lam, u, w), U_EDGES, W_EDGES, min_count=100)
    assert tb.counts[1, 1] < 100
    assert np.isnan(tb.values[1, 1])
    assert np.isfinite(tb.values[[0, 0, 1], [0, 1, 0]]).all()
    # The sparse bin and anything outside the table look up the constant fit.
    probe = tb.lookup(np.array([8.0, 20.0, 1.0]), np.array([0.6, 0.1, 0.1]))
    np.testing.assert_allclose(probe, tb.fallback)
    assert 1.0 < tb.fallback < 1.2


def test_too_few_turning_samples_is_an_error() -> None:
    u = np.full(100, 5.0)
    w = np.full(100, 0.01)  # |uω/g| = 0.005
    with pytest.raises(ValueError, match="no λ table"):
        fit_lambda_table(u, w, w, U_EDGES, W_EDGES)


# --- tyre_lambda ---------------------------------------------------------------------------


def _sim(h: float, t: float) -> dict:
    return {
        "com_height_m": h,
        "crown_radius_front_m": t,
        "crown_radius_rear_m": t,
        "wheel_radius_rear_m": 0.32,
        "roll_natural_freq_rad_s": 5.0,
        "sideslip_per_g_rad": 0.09,
    }


def test_tyre_lambda_is_one_for_a_knife_edge_tyre() -> None:
    assert tyre_lambda(_sim(0.55, 0.0)) == pytest.approx(1.0, abs=1e-12)
    lams = [tyre_lambda(_sim(0.55, t)) for t in (0.08, 0.04, 0.01, 1e-4)]
    assert np.all(np.diff(lams) < 0) and lams[-1] == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize(
    ("h", "t", "ay_g"), [(0.55, 0.075, 0.3), (0.6, 0.1, 0.5), (0.5, 0.05, 0.1)]
)
def test_tyre_lambda_matches_the_moment_balance(h: float, t: float, ay_g: float) -> None:
    """φ from the balance about the contact point, solved numerically: the resultant of gravity
    and the centripetal force passes through the contact, so a_y/g equals the centre of mass's
    lateral offset over its height, (h − t) sin φ / (t + (h − t) cos φ) (crown centre t above
    the contact, the centre of mass h − t beyond it along the leaned frame)."""
    phi = brentq(lambda p: (h - t) * np.sin(p) / (t + (h - t) * np.cos(p)) - ay_g, 0.0, 1.4)
    assert tyre_lambda(_sim(h, t), ay_g) == pytest.approx(np.tan(phi) / ay_g, rel=1e-9)


# --- the stage -----------------------------------------------------------------------------

SURVEY = {
    "type": "rectangle",
    "length_m": 167.0,
    "width_m": 124.0,
    "road_width_m": 7.3,
    "corner_radius_m": 10.0,
    "origin_en_m": [0.0, 0.0],
    "heading_deg": 90.0,
}


def _world_run(tmp_path, rid: str, direction: str, lam0: float, speed: float) -> dict:
    """Signals of a world where eqs. 2–3 hold exactly with λ = lam0: the gyro reads
    ω = ψ̇ / √(1 + (λ₀uψ̇/g)²), the inverse of ψ̇ = ω / √(1 − (λ₀uω/g)²)."""
    from pipeline.sim.route import block_route
    from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth

    survey = survey_from_config(SURVEY)
    route = block_route(
        survey, direction, laps=1.3, start_along_m=40.0, lane_offset_m=0.0,
        corner_radius_m=10.0, transition_m=4.0,
    )  # fmt: skip
    rider = RiderParams(
        cruise_speed_mps=speed, max_lateral_accel_mps2=0.4 * G, rest_start_s=3.0, rest_end_s=3.0
    )
    tr = simulate_truth(route, VehicleParams(sideslip_per_g_rad=0.0), rider, fs_hz=100.0)
    t_s = (tr.t_ns - tr.t_ns[0]) * 1e-9
    pd = np.gradient(np.unwrap(tr.psi), t_s)
    w = pd / np.sqrt(1.0 + (lam0 * tr.speed * pd / G) ** 2)
    n = tr.t_ns.size
    z = np.zeros(n)
    sig = {
        "t_ns": tr.t_ns,
        "speed_mps": tr.speed,
        "speed_accel_mps": tr.speed,
        "speed_circuit_mps": tr.speed,
        "stationary": tr.speed == 0.0,
        "gyro_x": z,
        "gyro_y": z,
        "gyro_z": w,
        "accel_x": z,
        "accel_y": z,
        "accel_z": z - G,
    }
    ref = {
        "t_ns": tr.t_ns,
        "x_m": tr.x,
        "y_m": tr.y,
        "yaw_rad": tr.psi,
        "roll_rad": tr.phi,
        "pitch_rad": tr.theta,
    }
    paths = {
        "signals": str(tmp_path / f"{rid}_s.parquet"),
        "reference": str(tmp_path / f"{rid}_r.parquet"),
    }
    write_table(paths["signals"], "signals", sig, {"test": True})
    write_table(paths["reference"], "reference", ref, {"test": True})
    return paths


def test_stage_in_a_constant_lambda_world(tmp_path) -> None:
    """Where eqs. 2–3 hold with λ₀, every variant finds λ₀ (scale 1) and the held-out paths stay
    on the truth's line."""
    from pipeline.stages.lambda_table import lambda_table_cv

    lam0 = 1.2
    specs = {"a": ("cw", 7.5), "b": ("ccw", 7.5), "c": ("cw", 11.0)}
    runs = {r: _world_run(tmp_path, r, d, lam0, v) for r, (d, v) in specs.items()}
    cfg_runs = {r: {"direction": d, "start": {"along_m": 40.0}} for r, (d, _) in specs.items()}
    nav = {"max_roll_deg": 60.0, "initial_pose": "survey"}
    out = tmp_path / "lt.json"
    lambda_table_cv(runs, str(out), str(tmp_path / "lt.png"), cfg_runs, SURVEY, nav)
    res = json.loads(out.read_text())
    assert res["constant_yaw_lambda"] == pytest.approx(lam0, abs=2e-3)
    vals = np.array(res["table_yaw"]["values"], dtype=float)
    assert np.isfinite(vals).sum() >= 2
    np.testing.assert_allclose(vals[np.isfinite(vals)], lam0, atol=5e-3)
    assert res["constant_xte_lambda"] == pytest.approx(lam0, abs=0.011)
    assert res["table_xte_scale"] == pytest.approx(1.0, abs=0.011)
    for row in res["cross_validation"]:
        for k in ("constant_yaw", "table_yaw", "constant_xte", "table_xte"):
            assert row[f"{k}_xte_rms_m"] < 0.5, (row["held_out"], k)
            assert row[f"{k}_on_road_fraction"] == 1.0


def test_bin_whose_optimum_is_off_the_search_range_falls_back() -> None:
    u, w = _samples(seed=4)
    lam = np.where(np.abs(w) < 0.4, 3.5, 1.1)  # 3.5: beyond LAMBDA_BOUNDS' upper edge
    ok = np.abs(lam * u * w / G) < 0.95
    u, w, lam = u[ok], w[ok], lam[ok]
    tb = fit_lambda_table(u, w, _psi_dot(lam, u, w), U_EDGES, W_EDGES, min_count=50)
    assert np.isnan(tb.values[:, 0]).all() and (tb.counts[:, 0] >= 50).all()
    np.testing.assert_allclose(tb.values[:, 1], 1.1, atol=1e-5)


def test_run_folds_are_leave_one_out_up_to_the_limit_then_consecutive_blocks() -> None:
    from pipeline.stages.lambda_table import MAX_FOLDS, run_folds

    ids = [f"r{i}" for i in range(MAX_FOLDS)]
    assert run_folds(ids) == [[r] for r in ids]
    ids = [f"r{i:02d}" for i in range(96)]
    folds = run_folds(ids)
    assert len(folds) == MAX_FOLDS
    assert [r for f in folds for r in f] == ids  # each run once, config order
    assert {len(f) for f in folds} == {16}
    sizes = {len(f) for f in run_folds(ids[:25])}
    assert sizes <= {4, 5} and len(run_folds(ids[:25])) == MAX_FOLDS


def test_cross_validation_never_trains_on_a_held_out_run(monkeypatch) -> None:
    """With more runs than folds, every run gets a row, scored by a fit that did not see it."""
    from pipeline.stages import lambda_table as lt

    seen: list[set[str]] = []

    class Run:
        def __init__(self, rid: str) -> None:
            self.rid, self.direction = rid, "cw"

        def scores(self, lam: float) -> dict[str, float]:
            return {"xte_rms_m": 1.0, "on_road_fraction": 1.0}

    class Table:
        values = np.ones((2, 2))

    def fake_fit(train):
        seen.append({r.rid for r in train})
        return dict.fromkeys(lt.VARIANTS, 1.0) | {"table_xte": (Table(), 1.0)}, Table()

    monkeypatch.setattr(lt, "fit_variants", fake_fit)
    monkeypatch.setattr(lt, "_apply", lambda v, run: 1.0)
    monkeypatch.setattr(lt, "turning", lambda u, w, c: np.zeros(1, bool))
    monkeypatch.setattr(lt, "_table_json", lambda tb: {})
    data = {f"r{i:02d}": Run(f"r{i:02d}") for i in range(14)}
    for r in data.values():
        r.u = r.w = np.zeros(1)
    out: dict = {}
    lt._cross_validate(data, out)
    assert [row["held_out"] for row in out["cross_validation"]] == list(data)
    assert out["cross_validation_folds"] == lt.MAX_FOLDS
    folds = lt.run_folds(list(data))
    for fold, train in zip(folds, seen[: len(folds)], strict=True):
        assert train.isdisjoint(fold) and train | set(fold) == set(data)
    assert seen[-1] == set(data)  # the final fit uses every run


def test_figure_of_a_big_campaign_shows_the_spread(tmp_path, monkeypatch) -> None:
    """Past 12 runs the cross-validation panel is one box per variant, not 4 bars per run."""
    from pipeline.core.lambda_table import LambdaTable
    from pipeline.report import figures

    tb = LambdaTable(U_EDGES, W_EDGES, np.full((2, 2), 1.1), np.full((2, 2), 400), 1.1)
    keys = ("constant_yaw", "table_yaw", "constant_xte", "table_xte")
    cv = [{"held_out": f"r{i}"} | {f"{k}_xte_rms_m": 1.0 + i % 3 for k in keys} for i in range(20)]
    drawn = {}
    real = figures._save

    def spy(fig, out):
        drawn["bars"] = len(fig.axes[1].patches)
        drawn["title"] = fig.axes[1].get_title()
        real(fig, out)

    monkeypatch.setattr(figures, "_save", spy)
    figures.figure_lambda_table(tb, cv, str(tmp_path / "big.png"), 6)
    assert drawn == {"bars": 0, "title": "cross-validation, 6 folds of consecutive runs"}
    figures.figure_lambda_table(tb, cv[:6], str(tmp_path / "small.png"))
    assert drawn["bars"] == 24 and drawn["title"].startswith("leave-one-run-out")
    assert (tmp_path / "big.png").stat().st_size > 0
