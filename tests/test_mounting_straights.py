"""Issue #26 item 2: the mounting measured where the frame is upright on any tyre.

One simulated run laps the block one way (clockwise: every corner a right turn) on the
simulator's default toroidal tyres, with a drawn 2°-per-axis mounting. The frame leans past
eq. 2's balance angle in every corner (Appendix A), so the mean specific force while moving is
biased in roll; the straight, steady stretches are not.

Two things on the simulated road are not the mount and no accelerometer-only estimate can tell
them from it, so the test switches them off and says so: the road's camber (a toroidal tyre on a
crossfall leans the balanced frame on every straight, the same way on a one-way lap) and the
accelerometer's own bias, cross-axis and temperature terms (a bias b tilts the measured up axis
by b/g). The road's grade stays: it differs by side, and the ± must cover it.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from pipeline.core.motion import mounting_from_specific_force, stretches_of, tilt_deg
from pipeline.frames import FLU_TO_FRD
from pipeline.init_campaign import _fmt_mounting
from pipeline.sim.imu_sensor import rotvec_to_matrix
from pipeline.stages.alignment import estimate_mounting


@pytest.fixture(scope="module")
def oval(default_config):
    """A one-way (clockwise) 1.25-lap block ride, in sensor FLU axes as a ROS log carries them."""
    import pipeline.campaign_sim as cs

    cfg = default_config
    run = copy.deepcopy(cfg["runs"]["cw1"])
    run["simulate"].update(laps=1.25, rest_start_s=5.0, rest_end_s=3.0)
    sim = copy.deepcopy(cfg["simulation"])
    sim["imu"] = {**sim["imu"], "misalignment_deg": 2.0}
    sim["road"] = {**sim["road"], "camber_pct": [0.0, 0.0, 0.0, 0.0]}
    orig = cs.imu_model

    def accel_without_tilt_errors(s):
        m = orig(s)
        a = replace(
            m.accel,
            turn_on_bias_sigma=0.0,
            bias_instability_sigma=0.0,
            random_walk=0.0,
            cross_axis_sigma=0.0,
            temp_bias_sigma=0.0,
        )
        return replace(m, accel=a)  # noise, scale factor and the whole gyro stay

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(cs, "imu_model", accel_without_tilt_errors)
        r = cs.simulate_run_in_memory(run, cfg["survey"], sim)
    # The IMU's axes are FRD up to the drawn misalignment R_b_s; a ROS log carries them as FLU.
    r_bs = rotvec_to_matrix(r.drawn["imu_mounting_rotvec_rad"])
    r_true = FLU_TO_FRD @ r_bs @ FLU_TO_FRD  # FLU from sensor FLU
    tt = r.truth.take(r.imu_idx)
    return {
        "t": r.imu["t_ns"],
        "accel": r.imu["accel"] @ FLU_TO_FRD.T,
        "gyro": r.imu["gyro"] @ FLU_TO_FRD.T,
        "t_spd": r.speed["t_ns"],
        "speed": r.speed["speed"],
        "v_true": tt.speed,
        "r_true": r_true,
        # Roll and pitch as the estimator defines them: the up axis in the sensor frame.
        "tilt_true": tilt_deg(r_true.T @ np.array([0.0, 0.0, 1.0])),
        "pose_true": (tt.x, tt.y, tt.psi),
        "direction": run["direction"],
        "survey": cfg["survey"],
    }


def _est(o, sl=slice(None), accel=None):
    a = o["accel"] if accel is None else accel
    t = o["t"][sl]
    ts = (o["t_spd"] >= t[0]) & (o["t_spd"] <= t[-1])
    return estimate_mounting(t, a[sl], o["gyro"][sl], o["t_spd"][ts], o["speed"][ts])


def test_one_way_ride_tilt_within_2_sigma_where_the_mean_while_moving_is_biased(oval):
    """Within 2σ, not 1σ: σ is a standard error from ~5 stretches (4 degrees of freedom), so a
    correct estimate misses 1σ in a third of rides; 2σ is what the issue's coverage check asks
    (item 3). The measured misses here are a fraction of σ (roll ~0.9σ, pitch ~0.4σ)."""
    rot, qa = _est(oval)
    assert qa["applied"] and qa["tilt_from"] == "straight_stretches" and not qa["fallback"]
    assert qa["stretches"] >= 4  # the straights of 1.25 laps, each counted once
    roll_t, pitch_t = oval["tilt_true"]
    # The drawn mounting is big enough that identity would miss it by many σ.
    assert abs(roll_t) > 0.5 and abs(pitch_t) > 0.5
    assert qa["roll_deg"] == pytest.approx(roll_t, abs=2 * qa["roll_sigma_deg"])
    assert qa["pitch_deg"] == pytest.approx(pitch_t, abs=2 * qa["pitch_sigma_deg"])
    # The rotation applied levels the straights: the vehicle's up axis maps to FLU z.
    up_est = np.asarray(rot).T @ [0.0, 0.0, 1.0]
    up_true = oval["r_true"].T @ [0.0, 0.0, 1.0]
    assert np.degrees(np.arccos(np.clip(up_est @ up_true, -1, 1))) < 0.5
    # The old estimate, the mean specific force over all motion, on the same log: every corner
    # is a right turn leaning the frame past balance, so its roll is off by far more than the
    # new estimate's error and σ.
    u = np.interp(oval["t"], oval["t_spd"], oval["speed"])
    old = mounting_from_specific_force(
        oval["accel"], stretches_of(u > 1.0, oval["t"], 0.0), min_stretches=1
    )
    assert old is not None
    assert abs(old.roll_deg - roll_t) > 0.3
    assert abs(old.roll_deg - roll_t) > 10 * abs(qa["roll_deg"] - roll_t)


def _side_stand(o, lean_deg):
    """The log with the machine leant ``lean_deg`` about its forward axis wherever it stands."""
    c, s = np.cos(np.deg2rad(lean_deg)), np.sin(np.deg2rad(lean_deg))
    rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    lean_in_sensor = o["r_true"].T @ rx @ o["r_true"]  # the lean, in sensor axes
    a = o["accel"].copy()
    at_rest = o["v_true"] < 1e-3
    a[at_rest] = a[at_rest] @ lean_in_sensor.T
    return a, at_rest


def test_a_side_stand_lean_at_rest_does_not_set_the_mounting(oval):
    a, at_rest = _side_stand(oval, 12.0)
    assert at_rest.sum() > 500  # 8 s of rest at 100 Hz, leant 12°
    _, qa = _est(oval, accel=a)
    assert qa["applied"] and qa["tilt_from"] == "straight_stretches" and not qa["fallback"]
    roll_t, pitch_t = oval["tilt_true"]
    assert qa["roll_deg"] == pytest.approx(roll_t, abs=2 * qa["roll_sigma_deg"])
    assert qa["pitch_deg"] == pytest.approx(pitch_t, abs=2 * qa["pitch_sigma_deg"])


def test_rest_is_used_only_as_a_flagged_fallback(oval):
    """The first rest and 4 s of pulling away: no straight, steady stretch; the rest (on its
    stand, leant 12°) gives the tilt, and the QA and init's summary say it is a fallback."""
    a, _ = _side_stand(oval, 12.0)
    moving = np.flatnonzero(oval["v_true"] > 0.5)
    t_go = oval["t"][moving[0]]
    sl = slice(0, int(np.searchsorted(oval["t"], t_go + 4_000_000_000)))
    rot, qa = _est(oval, sl, accel=a)
    assert rot is not None
    assert qa["applied"] and qa["fallback"] is True and qa["tilt_from"] == "rest"
    assert qa["straight_stretches"] < 3 and qa["rest_intervals"] == 1
    assert "side stand" in qa["warning"]
    assert qa["roll_sigma_deg"] is None  # one rest: no scatter to measure a ± from
    # It is the stand's lean that was measured, that is why it is flagged (not all 12°: the
    # 1 Hz low-pass blends the upright pull-away into the rest's last second).
    assert 10.0 < abs(qa["roll_deg"] - oval["tilt_true"][0]) < 12.5
    line = _fmt_mounting(qa)
    assert "FALLBACK" in line and "one stretch" in line


def test_too_few_straight_stretches_and_no_rest_keep_the_identity_with_the_reason(oval):
    """From 6 s (pulling away, past the first rest) to 45 s: two straights and two corners."""
    t0 = oval["t"][0]
    sl = (oval["t"] >= t0 + 6_000_000_000) & (oval["t"] <= t0 + 45_000_000_000)
    assert oval["v_true"][sl].min() > 0.2  # no rest in the piece
    rot, qa = _est(oval, sl)
    assert rot is None and qa["applied"] is False
    assert 0 < qa["straight_stretches"] < 3
    assert f"{qa['straight_stretches']} straight, steady stretch" in qa["reason"]
    assert "no rest" in qa["reason"] and "identity" in qa["reason"]
    assert _fmt_mounting(qa).startswith("identity (")


def test_straight_stretches_need_steady_speed_above_the_floor():
    """A synthetic ride: straight at 8 m/s, then a turn, straight while braking hard, straight
    at walking pace: only the first counts."""
    from pipeline.core.motion import straight_stretches

    t = (np.arange(4000) * 1e7).astype(np.int64)  # 40 s at 100 Hz
    yaw = np.zeros(4000)
    yaw[1000:1500] = 0.4  # a 5 s turn
    v = np.full(4000, 8.0)
    dv = np.zeros(4000)
    dv[1500:2500] = -1.0  # braking from 8 to ... over 10 s
    v[2500:] = 1.0  # walking pace
    st = straight_stretches(t, yaw, v, dv)
    assert st == [(0, 1000)]


def _best_lambda(o, rot, lambdas):
    """The Basic Algorithm's best λ (XTE RMS against the block) on the log levelled by ``rot``:
    the yaw gyro is FRD z of the rotated rate, its bias the initial rest's mean (Fig. 15), both
    signals low-passed at 3 Hz (the condition stage's default), from the first motion at the true
    pose there."""
    from pipeline.campaign import survey_from_config
    from pipeline.core.conditioning import butter_lowpass
    from pipeline.core.metrics import distance_travelled, first_lap_index
    from pipeline.core.navigate import Pose2D
    from pipeline.core.sweep import sweep_lambda

    t = o["t"]
    go = int(np.flatnonzero(o["v_true"] > 0.5)[0])
    w = -(o["gyro"] @ np.asarray(rot).T)[:, 2]  # FLU z up → FRD z down
    w = butter_lowpass(w - w[: go - 50].mean(), 100.0, 3.0, 4)
    u = butter_lowpass(np.interp(t, o["t_spd"], o["speed"]), 100.0, 3.0, 4)
    x, y, psi = o["pose_true"]
    survey = survey_from_config(o["survey"])
    sl = slice(go, None)
    dist = distance_travelled(t[sl], u[sl])
    m = sweep_lambda(
        t[sl],
        u[sl],
        w[sl],
        Pose2D(x[go], y[go], psi[go]),
        lambdas,
        survey,
        o["direction"],
        dist,
        first_lap_index(dist, survey.perimeter_m),
        max_roll=np.deg2rad(60.0),
    )
    return float(lambdas[int(np.nanargmin(m["xte_rms_m"]))])


def test_best_lambda_with_the_estimated_mounting_is_the_true_mountings(oval):
    """Issue #26 acceptance: the sweep's best λ with the estimated mounting within 0.01 of the
    one with the true mounting, where the mean-while-moving mounting moves it further."""
    lambdas = np.round(np.arange(0.8, 1.6001, 0.005), 3)
    rot, qa = _est(oval)
    assert qa["applied"]
    u = np.interp(oval["t"], oval["t_spd"], oval["speed"])
    old = mounting_from_specific_force(
        oval["accel"], stretches_of(u > 1.0, oval["t"], 0.0), min_stretches=1
    )
    lam_true = _best_lambda(oval, oval["r_true"], lambdas)
    lam_est = _best_lambda(oval, rot, lambdas)
    lam_old = _best_lambda(oval, old.rotation, lambdas)
    assert 0.9 < lam_true < 1.5  # an interior optimum, not the grid's edge
    assert abs(lam_est - lam_true) <= 0.01
    print(f"best λ: true {lam_true}, estimated {lam_est}, mean while moving {lam_old}")
    assert abs(lam_old - lam_true) > abs(lam_est - lam_true)
