"""Issue #16 items 2-4: truth kept from the estimator, the road and the machine, effect switches."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from pipeline.campaign_sim import draw_run, simulate_run_in_memory
from pipeline.frames import G
from pipeline.sim import vibration as vibration_mod
from pipeline.sim.effects import Effects
from pipeline.sim.road import RoadProfile, block_road
from pipeline.sim.route import RoutePath
from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth
from pipeline.sim.vibration import VibrationParams, anti_alias, engine_rpm, imu_input


@pytest.fixture(scope="module")
def cfg():
    from pipeline.config import load_config

    return load_config(Path(__file__).resolve().parents[1] / "config" / "config.yaml")


def _short(cfg, run_id="cw1", laps=0.35, **effects):
    run = copy.deepcopy(cfg["runs"][run_id])
    run["simulate"]["laps"] = laps
    run["simulate"]["rest_start_s"] = 5.0
    run["simulate"]["rest_end_s"] = 2.0
    sim = copy.deepcopy(cfg["simulation"])
    sim["effects"] = {**sim.get("effects", {}), **effects}
    return run, sim


def _straight(length=200.0, ds=0.05):
    s = np.arange(0.0, length, ds)
    z = np.zeros_like(s)
    return RoutePath(s, s.copy(), z, z, z)


# ------------------------------------------------------------------------------------------
# Item 2: per-run draws, kept from the estimator
# ------------------------------------------------------------------------------------------


def test_draws_are_seeded_independent_of_switches_and_not_the_catalogue(cfg) -> None:
    sim = cfg["simulation"]
    runs = cfg["runs"]
    d1 = draw_run(runs["cw1"], sim)
    assert d1 == draw_run(runs["cw1"], sim)
    assert d1 != draw_run(runs["cw2"], sim)
    # The machine differs from the catalogue the config (and the estimator) state.
    assert d1["wheel_radius_rear_m"] != sim["wheel_radius_rear_m"]
    assert d1["crown_radius_rear_m"] != sim["crown_radius_rear_m"]
    assert d1["speed_calibration_error"] != 0 and d1["start_heading_error_rad"] != 0
    # Switching one effect off changes no other draw.
    off = dict(sim, effects={"vibration": False, "road": False, "lean_dynamics": False})
    assert draw_run(runs["cw1"], off) == d1
    ideal = draw_run(runs["cw1"], dict(sim, effects={"sensor_errors": False}))
    assert ideal["speed_calibration_error"] == 0 and ideal["start_heading_error_rad"] == 0
    assert ideal["wheel_radius_rear_m"] == d1["wheel_radius_rear_m"]
    nominal = draw_run(runs["cw1"], dict(sim, effects={"machine_draws": False}))
    assert nominal["wheel_radius_rear_m"] == sim["wheel_radius_rear_m"]
    # Across many seeds the draws have the configured spread.
    cal = [draw_run({"simulate": {"seed": k}}, sim)["speed_calibration_error"] for k in range(400)]
    assert np.std(cal) == pytest.approx(sim["draws"]["speed_calibration_sigma"], rel=0.15)


def test_estimator_defaults_are_the_catalogue_values(cfg) -> None:
    """Refined tyre radii and the toroidal model's h, t are the catalogue values (config), not a
    run's drawn machine."""
    nav = cfg["navigate"]
    sim = cfg["simulation"]
    assert nav["refined"]["r1_m"] + nav["refined"]["r2_m"] == pytest.approx(
        sim["wheel_radius_rear_m"]
    )
    assert nav["refined"]["r2_m"] == pytest.approx(sim["crown_radius_rear_m"])
    assert nav["roll_params"]["toroidal"]["h"] == pytest.approx(sim["com_height_m"])
    for rid in cfg["runs"]:
        d = draw_run(cfg["runs"][rid], sim)
        assert d["crown_radius_rear_m"] != nav["refined"]["r2_m"]
        assert d["com_height_m"] != nav["roll_params"]["toroidal"]["h"]


def test_speed_circuit_reads_its_calibration_error(cfg) -> None:
    """Upright at steady speed the circuit reads v·R_cal/R_true = v(1 + ε)."""
    run, sim = _short(cfg, road=False, vibration=False, rider_lean=False)
    r = simulate_run_in_memory(run, cfg["survey"], sim)
    tr, d = r.truth, r.drawn
    t_v = r.speed["t_ns"]
    v_true = np.interp(t_v, tr.t_ns, tr.speed)
    lean = np.interp(t_v, tr.t_ns, np.abs(tr.phi))
    ok = (v_true > 7.0) & (lean < np.deg2rad(0.5))
    assert ok.sum() > 100
    ratio = np.median(r.speed["speed"][ok] / v_true[ok])
    assert ratio == pytest.approx(1 + d["speed_calibration_error"], abs=1e-3)
    assert abs(d["speed_calibration_error"]) > 2e-3  # the test can tell


def test_sensor_errors_off_gives_an_ideal_imu_and_circuit(cfg) -> None:
    run, sim = _short(cfg, sensor_errors=False, vibration=False)
    r = simulate_run_in_memory(run, cfg["survey"], sim)
    tr = r.truth
    # Ideal IMU: the anti-alias filtered truth, to the LSB.
    w_aa, _ = imu_input(
        (tr.t_ns - tr.t_ns[0]) * 1e-9,
        tr.gyro,
        tr.specific_force,
        tr.speed,
        r.imu_idx,
        VibrationParams(),
        None,
    )
    assert np.abs(r.imu["gyro"] - w_aa).max() < 150 / 32768 * np.pi / 180
    # Ideal circuit upright: reads the true speed.
    t_v = r.speed["t_ns"]
    v_true = np.interp(t_v, tr.t_ns, tr.speed)
    lean = np.interp(t_v, tr.t_ns, np.abs(tr.phi))
    ok = (v_true > 7.0) & (lean < np.deg2rad(0.5))
    assert np.median(r.speed["speed"][ok] / v_true[ok]) == pytest.approx(1.0, abs=5e-4)
    assert r.drawn["start_heading_error_rad"] == 0.0


def test_start_heading_error_is_corrected_by_the_rider(cfg) -> None:
    run, sim = _short(cfg, road=False, vibration=False)
    run["simulate"]["seed"] = 7
    sim["wander_m"] = 0.0
    r = simulate_run_in_memory(run, cfg["survey"], sim)
    d = r.drawn["start_heading_error_rad"]
    tr = r.truth
    from pipeline.campaign import start_pose, survey_from_config

    p0 = start_pose(run, survey_from_config(cfg["survey"]))
    sideslip_free = tr.speed < 0.1
    err0 = np.angle(np.exp(1j * (tr.psi[sideslip_free][0] - p0.psi)))
    assert err0 == pytest.approx(d, abs=1e-5)
    # The rider steers back onto his line: 60 m on, heading and lateral offset are corrected.
    i = np.flatnonzero(tr.route_s > 60.0)[0]
    assert abs(np.angle(np.exp(1j * (tr.psi[i] - p0.psi)))) < 0.1 * abs(d)
    off_line = np.abs((tr.x - p0.x) * -np.sin(p0.psi) + (tr.y - p0.y) * np.cos(p0.psi))
    assert abs(off_line[i] - sim["lane_offset_m"]) < 0.1


# ------------------------------------------------------------------------------------------
# Item 3: vibration, anti-alias, road, lever arm, rider lean
# ------------------------------------------------------------------------------------------


def test_engine_fundamental_in_band() -> None:
    p = VibrationParams()
    v = np.linspace(0.0, 20.0, 401)
    f1 = 2 * engine_rpm(v, p) / 60
    assert f1.min() >= 30.0 and f1.max() <= 200.0


def test_anti_alias_then_sampling_aliases_as_the_filter_says() -> None:
    """A 96 Hz tone through a 2-pole 50 Hz Butterworth, sampled at 100 Hz, shows at 4 Hz with
    amplitude |H(96 Hz)| = 1/√(1 + (96/50)⁴); unfiltered it would alias at full amplitude."""
    fs_hi, f0 = 4000.0, 96.0
    t = np.arange(0, 20.0, 1 / fs_hi)
    x = np.sin(2 * np.pi * f0 * t)[:, None]
    p = VibrationParams(anti_alias_hz=50.0, anti_alias_order=2)
    y = anti_alias(x, fs_hi, p)[::40, 0][200:]
    ts = t[::40][200:]
    fit = np.linalg.lstsq(
        np.column_stack([np.sin(2 * np.pi * 4 * ts), np.cos(2 * np.pi * 4 * ts)]), y, rcond=None
    )[0]
    assert np.hypot(*fit) == pytest.approx(1 / np.sqrt(1 + (96 / 50) ** 4), rel=0.02)
    raw = x[::40, 0][200:]
    fit_raw = np.linalg.lstsq(
        np.column_stack([np.sin(2 * np.pi * 4 * ts), np.cos(2 * np.pi * 4 * ts)]), raw, rcond=None
    )[0]
    assert np.hypot(*fit_raw) == pytest.approx(1.0, rel=0.01)


def test_vibration_in_blocks_equals_one_block() -> None:
    """imu_input generates and filters the 4 kHz vibration block by block (bounded memory on long
    logs); over a run of several blocks it must equal the whole signal generated at once,
    filtered by anti_alias, and sampled at the IMU indices."""
    fs, up = 1000.0, 4
    n = 2 * vibration_mod.BLOCK // up + 777  # > 2 blocks at the internal rate, a ragged end
    t = np.arange(n) / fs
    speed = np.clip(t - 5.0, 0.0, 12.0)  # rest, then accelerating through the gears
    zeros = np.zeros((n, 3))
    idx = np.arange(0, n, 10)
    p = VibrationParams()
    g, a = imu_input(t, zeros, zeros, speed, idx, p, np.random.default_rng(7))
    t_hi = np.arange((n - 1) * up + 1) / (fs * up)
    vg, va = vibration_mod.vibration(t_hi, np.interp(t_hi, t, speed), p, np.random.default_rng(7))
    # To rounding: the firing phase (~1e4 rad here) is summed per block with a carry; either
    # sum drifts from the exact phase by up to n·ulp (~1e-8 rad over 1e5 terms), amplitudes are
    # ~1 m/s². A state lost at a block edge (phase or filter restarted) shows as ~0.1-1.
    np.testing.assert_allclose(g, anti_alias(vg, fs * up, p)[idx * up], rtol=0, atol=1e-6)
    np.testing.assert_allclose(a, anti_alias(va, fs * up, p)[idx * up], rtol=0, atol=1e-6)


def test_road_noise_has_the_configured_rms_at_10_mps() -> None:
    """The road part is scaled by its band-pass filter's stationary rms (its impulse response's
    2-norm), so at 10 m/s each axis has the configured rms (no engine: amplitudes zero)."""
    p = VibrationParams(engine_accel_mps2=(0.0, 0.0, 0.0), engine_gyro_rad_s=(0.0, 0.0, 0.0))
    fs = 4000.0
    t = np.arange(int(60 * fs)) / fs
    vg, va = vibration_mod.vibration(t, np.full(t.size, 10.0), p, np.random.default_rng(3))
    rms = np.sqrt(np.mean(np.column_stack([vg, va])[int(fs) :] ** 2, axis=0))
    want = np.concatenate([p.road_gyro_rms_rad_s, p.road_accel_rms_mps2])
    # 59 s of an 8-80 Hz band: ~6500 independent samples, so the rms is within a few %.
    np.testing.assert_allclose(rms, want, rtol=0.05)


def test_vibration_reaches_the_imu_only_when_on(cfg) -> None:
    run, sim = _short(cfg, sensor_errors=False)
    on = simulate_run_in_memory(run, cfg["survey"], sim)
    run2, sim2 = _short(cfg, sensor_errors=False, vibration=False)
    off = simulate_run_in_memory(run2, cfg["survey"], sim2)
    np.testing.assert_array_equal(on.truth.specific_force, off.truth.specific_force)
    d = on.imu["accel"] - off.imu["accel"]
    rest = on.truth.speed[on.imu_idx] == 0
    # At rest the idling engine (≈ 37 Hz firing) shakes the IMU; filtered, still > 0.05 m/s² rms.
    assert np.sqrt(np.mean(d[rest, 2] ** 2)) > 0.05
    assert np.sqrt(np.mean(d[~rest, 2] ** 2)) > 0.1


def test_lever_arm_adds_alpha_cross_r_and_centripetal() -> None:
    """f(IMU at r) − f(IMU at G) = α × r + ω × (ω × r) in body axes (rigid body kinematics)."""
    s = np.arange(0.0, 300.0, 0.05)
    k = np.where((s > 80) & (s < 140), 1 / 15.0, 0.0) - np.where((s > 180) & (s < 220), 1 / 12.0, 0)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * 0.05)])
    x = np.concatenate([[0.0], np.cumsum(np.cos(psi[:-1]) * 0.05)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(psi[:-1]) * 0.05)])
    route = RoutePath(s, x, y, psi, k)
    r = np.array([0.4, 0.1, -0.3])
    vp = VehicleParams(imu_lever_arm_m=tuple(r))
    rider = RiderParams(cruise_speed_mps=7.0, rest_start_s=1.0, rest_end_s=1.0)
    on = simulate_truth(route, vp, rider)
    off = simulate_truth(route, vp, rider, effects=Effects(lever_arm=False))
    w = on.gyro
    alpha = np.gradient(w, 1e-3, axis=0)
    pred = np.cross(alpha, r) + np.cross(w, np.cross(w, r))
    diff = on.specific_force - off.specific_force
    m = slice(100, -100)
    assert np.sqrt(np.mean(pred[m] ** 2)) > 0.05
    assert np.sqrt(np.mean((diff - pred)[m] ** 2)) < 0.02 * np.sqrt(np.mean(pred[m] ** 2))


def test_cambered_road_centre_of_mass_above_the_contact_point() -> None:
    """Upright running on a cambered straight, G stands above P: with the crown centre t sin c
    downhill of P, the lean from the vertical is −asin(t sin c/(h − t)) (e = 0)."""
    route = _straight()
    c = np.deg2rad(3.0)
    z = np.zeros_like(route.s)
    road = RoadProfile(route.s, z, np.full_like(z, c), z, z)
    vp = VehicleParams(spin_inertia_per_mass_m=0.0, imu_lever_arm_m=(0.0, 0.0, 0.0))
    tr = simulate_truth(route, vp, RiderParams(cruise_speed_mps=8.0, rest_start_s=1.0), road=road)
    m = (tr.speed > 7.9) & (tr.route_s > 60) & (tr.route_s < 140)
    expect = -np.arcsin(vp.crown_radius_m * np.sin(c) / (vp.com_height_m - vp.crown_radius_m))
    np.testing.assert_allclose(tr.lean[m], expect, atol=np.deg2rad(0.02))
    assert abs(expect) > np.deg2rad(0.3)


def test_block_road_closes_and_applies_grade(cfg) -> None:
    from pipeline.campaign import survey_from_config
    from pipeline.sim.route import block_route

    survey = survey_from_config(cfg["survey"])
    route = block_route(
        survey,
        "ccw",
        laps=2.0,
        start_along_m=40.0,
        lane_offset_m=0.5,
        corner_radius_m=10.0,
        transition_m=4.0,
    )
    spec = {"grade_pct": [2.0, 0.0, -1.0, 0.0], "camber_pct": [2.0, 0, 0, 2.0]}
    road = block_road(route, "ccw", survey, spec, np.random.default_rng(0))
    lap = route.s[-1] / 2
    i = np.searchsorted(route.s, lap)
    assert abs(road.elevation[i] - road.elevation[0]) < 0.05  # closes within 5 cm over a lap
    assert np.ptp(road.elevation) > 1.0
    on0 = route.side == 0
    # A ccw rider runs side 0 backwards: downhill; the outside of the block is on his right.
    assert np.median(road.grade[on0]) < 0 and np.median(road.camber[on0]) > 0


def test_rider_lean_separates_frame_from_centre_of_mass() -> None:
    route = RoutePath(*_straight().__dict__.values())
    s = route.s
    k = np.where((s > 80) & (s < 150), 1 / 20.0, 0.0)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * 0.05)])
    route = RoutePath(s, s.copy(), np.zeros_like(s), psi, k)
    vp = VehicleParams(rider_lean_ratio=-0.5)
    rider = RiderParams(cruise_speed_mps=7.0, rest_start_s=1.0)
    tr = simulate_truth(route, vp, rider)
    arc = (tr.route_s > 120) & (tr.route_s < 140)
    # Leaning out (ratio < 0) the frame leans more than the CoM: φ_f = φ − μΔ, Δ = ratio·φ.
    np.testing.assert_allclose(
        tr.phi[arc], tr.lean[arc] * (1 + 0.5 * vp.rider_moment_share), rtol=0.01
    )
    off = simulate_truth(route, vp, rider, effects=Effects(rider_lean=False))
    np.testing.assert_array_equal(off.phi, off.lean)


def test_switches(cfg) -> None:
    route = _straight(300.0)
    s = route.s
    k = np.where((s > 80) & (s < 150), 1 / 20.0, 0.0)
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * 0.05)])
    route = RoutePath(s, s.copy(), np.zeros_like(s), psi, k)
    vp, rider = VehicleParams(), RiderParams(cruise_speed_mps=7.0, rest_start_s=1.0)
    base = simulate_truth(route, vp, rider, effects=Effects(rider_lean=False))
    # the rear wheel rolls on r1 + r2 cos φ: at least the steady lean of the 20 m arc's shrink
    phi0 = np.arctan(7.0**2 / 20.0 / G)
    assert np.ptp(base.rolling_radius) > 0.9 * vp.crown_radius_rear_m * (1 - np.cos(phi0))
    flat = simulate_truth(route, vp, rider, effects=Effects(leaned_wheel_radius=False))
    assert np.ptp(flat.rolling_radius) == 0.0
    noslip = simulate_truth(route, vp, rider, effects=Effects(sideslip=False, rider_lean=False))
    heading_path = np.arctan2(np.gradient(noslip.y), np.gradient(noslip.x))
    m = noslip.speed > 2
    assert np.abs(np.angle(np.exp(1j * (noslip.psi - heading_path)))[m]).max() < 1e-3
    nopitch = simulate_truth(route, vp, rider, effects=Effects(braking_pitch=False))
    assert np.abs(nopitch.theta).max() < np.abs(base.theta).max()
    assert np.abs(base.lat_accel).max() > 0.2 * G
