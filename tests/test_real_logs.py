"""Real-world faults injected into a simulated log, with known true values, through ``motonav
init`` and the stages: no rest, a stale speed at a stop, a GNSS clock offset, a tilted mount,
GNSS holes, a variant that cannot run, no survey.

The simulator's truth (its Odometry) is kept out of the faulted log: the log carries a GNSS
track made from it (NavSatFix, 10 Hz, with holes), as a real logger would.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from _campaigns import ingest_and_condition

from pipeline.config import stage_params
from pipeline.io.geodesy import enu_to_geodetic
from pipeline.io.mcap import Channel, read_topic, write_ros2_mcap
from pipeline.io.ros2 import cdr
from pipeline.io.tables import read_table
from pipeline.stages.simulate import simulate_run

ORIGIN = (57.7, 11.97, 20.0)


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


@pytest.fixture(scope="module")
def sim_log(tmp_path_factory, default_config):
    p = stage_params(default_config, "simulate", "cw1")
    p["run"] = {**p["run"], "simulate": {**p["run"]["simulate"], "laps": 1.0}}
    out = tmp_path_factory.mktemp("sim") / "cw.mcap"
    simulate_run(out, "cw1", p["run"], p["survey"], p["simulation"], p["topics"], p["t0_ns"])
    return {
        "imu": read_topic(out, "/imu/data"),
        "speed": read_topic(out, "/vehicle/speed"),
        "truth": read_topic(out, "/truth/odom"),
    }


def faulted_log(
    sim: dict,
    path,
    *,
    no_rest: bool = False,
    gnss_late_s: float = 0.0,
    tilt_deg: float = 0.0,
    stale_speed: bool = False,
    gnss_hole_s: tuple[float, float] | None = None,
    no_speed: bool = False,
    accel_sign: float = 1.0,
) -> dict:
    """Write a log with the faults asked for; returns the true values of what was injected."""
    imu, spd, truth = sim["imu"], sim["speed"], sim["truth"]
    t_imu = imu.t_ns
    t0 = int(t_imu[0])
    keep_imu = np.ones(t_imu.size, bool)
    keep_spd = np.ones(spd.t_ns.size, bool)
    u = spd.columns["linear"][:, 0].copy()
    if no_rest:
        # Start and end while moving: the logger ran only while the vehicle was under way.
        v_truth = np.interp(t_imu, truth.t_ns, truth.columns["linear"][:, 0])
        moving = np.flatnonzero(v_truth > 2.0)
        a, b = t_imu[moving[0]], t_imu[moving[-1]]
        keep_imu = (t_imu >= a) & (t_imu <= b)
        keep_spd = (spd.t_ns >= a) & (spd.t_ns <= b)
    if stale_speed:
        # The logger repeats a stale 3 m/s through the first 10 s of the initial rest.
        stale = (spd.t_ns - t0) < 10e9
        u[stale] = 3.0
    r_sensor_from_flu = _rot_x(np.deg2rad(tilt_deg))
    gyro = imu.columns["angular_velocity"][keep_imu] @ r_sensor_from_flu.T
    acc = accel_sign * imu.columns["linear_acceleration"][keep_imu] @ r_sensor_from_flu.T
    ti = t_imu[keep_imu]
    imu_rows = cdr.encode(
        "sensor_msgs/msg/Imu", stamp_ns=ti, angular_velocity=gyro, linear_acceleration=acc
    )
    ts = spd.t_ns[keep_spd]
    spd_rows = cdr.encode(
        "geometry_msgs/msg/TwistStamped",
        stamp_ns=ts,
        linear=np.column_stack([u[keep_spd], np.zeros(ts.size), np.zeros(ts.size)]),
        angular=np.zeros((ts.size, 3)),
    )
    # GNSS at 10 Hz from the truth, stamped gnss_late_s late, with a hole.
    tg = truth.t_ns[::10]
    tg = tg[(tg >= ti[0]) & (tg <= ti[-1])]
    if gnss_hole_s:
        rel = (tg - t0) * 1e-9
        tg = tg[(rel < gnss_hole_s[0]) | (rel > gnss_hole_s[1])]
    pos = truth.columns["position"]
    east = np.interp(tg, truth.t_ns, pos[:, 0])
    north = np.interp(tg, truth.t_ns, pos[:, 1])
    lat, lon, alt = enu_to_geodetic(np.column_stack([east, north, np.zeros(tg.size)]), *ORIGIN)
    stamp = tg + int(gnss_late_s * 1e9)
    fix_rows = cdr.encode(
        "sensor_msgs/msg/NavSatFix",
        stamp_ns=stamp,
        status=np.zeros(tg.size, np.int8),
        latitude=lat,
        longitude=lon,
        altitude=alt,
    )
    channels = [
        Channel("/phone/imu", "sensor_msgs/msg/Imu", imu_rows, ti),
        Channel("/bike/speed", "geometry_msgs/msg/TwistStamped", spd_rows, ts),
        Channel("/phone/fix", "sensor_msgs/msg/NavSatFix", fix_rows, stamp),
    ]
    write_ros2_mcap(path, [c for c in channels if not (no_speed and c.topic == "/bike/speed")])
    # The true yaw-gyro bias: the log's yaw rate minus the true body rate (FLU z, sign-flipped
    # to FRD), over the samples kept.
    w_true = np.interp(ti, truth.t_ns, truth.columns["angular"][:, 2])
    return {
        "gyro_bias_frd_z": float(-np.mean(imu.columns["angular_velocity"][keep_imu, 2] - w_true)),
        "t_first_ns": int(ti[0]),
    }


def _run_stages(log, tmp_path, cfg_text: str | None = None):
    """``motonav init`` on the log, then ingest → condition → navigate → score as the rules do."""
    import yaml
    from snakemake.utils import validate

    from pipeline.config import schema_path
    from pipeline.init_campaign import init_campaign
    from pipeline.stages.navigate import navigate_run, variants
    from pipeline.stages.score import score_paths

    text = cfg_text or init_campaign([str(log)], str(tmp_path / "c.yaml"), echo=lambda s: None)
    cfg = yaml.safe_load(text)
    validate(cfg, str(schema_path()))
    rid = next(iter(cfg["runs"]))
    out = tmp_path / "r"
    ingest_and_condition(cfg, rid, log, out)
    n = stage_params(cfg, "navigate", rid)
    names = variants(cfg["navigate"])
    paths = {v: out / f"path_{v}.parquet" for v in names}
    navigate_run(
        out / "signals.parquet",
        out / "reference.parquet",
        paths,
        n["run"],
        n["survey"],
        n["navigate"],
        out / "wheel_ticks.parquet",
    )
    s = stage_params(cfg, "score", rid)
    score_paths(
        paths,
        out / "reference.parquet",
        out / "metrics.json",
        rid,
        s["run"],
        s["survey"],
        s["navigate"],
        s["score"],
    )
    return (
        cfg,
        json.loads((out / "qa.json").read_text()),
        json.loads((out / "condition.json").read_text()),
        json.loads((out / "metrics.json").read_text()),
        out,
    )


def test_init_finds_topics_by_schema_and_writes_a_config_that_validates(sim_log, tmp_path):
    log = tmp_path / "ride-01.mcap"
    faulted_log(sim_log, log)
    cfg, *_ = _run_stages(log, tmp_path)
    assert list(cfg["runs"]) == ["ride-01"]
    assert cfg["ingest"]["topics"] == {
        "imu": "/phone/imu",
        "speed": "/bike/speed",
        "reference": "/phone/fix",
        "wheel_ticks": None,
    }
    text = (tmp_path / "c.yaml").read_text()
    import yaml

    assert "survey" not in yaml.safe_load(text)  # no phantom block ...
    assert cfg["survey"]["type"] == "none"  # ... and the schema's default is no survey
    assert "# ride-01:" in text and "rest:" in text  # what each choice was based on


def test_no_rest_gnss_late_and_tilted_mount_are_found(sim_log, tmp_path):
    """A log that never stops, GNSS stamped 0.8 s late, the IMU tilted 20°: the offset, the
    mounting and a bias from the motion are estimated, and Basic follows the GNSS track."""
    log = tmp_path / "norest.mcap"
    true = faulted_log(sim_log, log, no_rest=True, gnss_late_s=0.8, tilt_deg=20.0)
    _, qa, cond, metrics, _ = _run_stages(log, tmp_path)
    ref_off = qa["clock_offset"]["reference"]
    assert ref_off["applied"]
    # Within half a GNSS sample: the course leads the heading by the sideslip's rate, which
    # the simulated machine has (thesis Sect. 5.5), so the peak is not exactly the clock's.
    assert ref_off["offset_s"] == pytest.approx(-0.8, abs=0.05)
    m = qa["mounting"]
    assert m["applied"] and m["roll_deg"] == pytest.approx(20.0, abs=1.0)
    assert cond["stationary_intervals_s"] == []
    assert cond["bias_method"] == "course" and cond["bias_method_requested"] == "auto"
    assert cond["gyro_bias_rad_s"][2] == pytest.approx(true["gyro_bias_frd_z"], abs=1.5e-3)
    basic = next(r for r in metrics["metrics"] if r["algorithm"] == "basic")
    # The simulated run carries its drawn speed-circuit calibration error (cw1: −2.4 %) and
    # start-heading error (issue #16), which no fault handling can remove: a few metres.
    assert basic["position_error_mean_m"] < 8.0
    assert "xte_rms_m" not in basic  # no survey, no survey metrics
    # Simplified needs a rest to anchor its accelerometer speed: skipped, with its reason,
    # while the other variants scored.
    assert "simplified" in metrics["skipped_variants"]
    assert "rest" in metrics["skipped_variants"]["simplified"]
    assert {r["algorithm"] for r in metrics["metrics"]} >= {"basic", "noroll"}


def test_stale_speed_at_rest_is_zeroed_and_gnss_holes_are_gaps(sim_log, tmp_path):
    log = tmp_path / "stale.mcap"
    faulted_log(sim_log, log, stale_speed=True, gnss_hole_s=(40.0, 43.0))
    _, qa, cond, _, out = _run_stages(log, tmp_path)
    chk = cond["speed_check"]
    # The stale 3 m/s ran for 10 s of the 15 s rest; the rest found trims its edges.
    assert 7.0 < chk["speed_while_reference_and_imu_stand_s"] <= 10.0
    sig, _ = read_table(out / "signals.parquet", "signals")
    rel = (sig["t_ns"] - sig["t_ns"][0]) * 1e-9
    assert np.all(sig["speed_mps"][(rel > 2) & (rel < 9)] < 0.05)
    assert qa["reference"]["gaps_over_2s"] == 1
    assert cond["bias_method"] == "interpolated"  # the rest was found despite the stale speed


def test_a_path_that_never_moves_is_not_scored(tmp_path):
    from pipeline.stages.score import score_path

    t = np.arange(0, 10_000_000_000, 10_000_000, dtype=np.int64)
    z = np.zeros(t.size)
    cols = {"t_ns": t, "x_m": z, "y_m": z, "speed_mps": z, "roll_rad": z}
    ref = {"t_ns": t, "x_m": z, "y_m": z, "roll_rad": z}
    with pytest.raises(ValueError, match="never moves"):
        score_path(
            cols,
            ref,
            None,
            "cw",
            {
                "alignment": "none",
                "align_seconds": None,
                "drift_segments_m": [100.0],
                "corner_window_m": 25.0,
            },
        )


def test_a_phone_log_without_speed_takes_the_gnss_ground_speed(sim_log, tmp_path):
    log = tmp_path / "phone.mcap"
    faulted_log(sim_log, log, no_speed=True, tilt_deg=-35.0)
    cfg, qa, _, metrics, out = _run_stages(log, tmp_path)
    assert cfg["runs"]["phone"]["speed_from_reference"] is True
    assert qa["speed"]["source"] == "reference"
    assert qa["mounting"]["roll_deg"] == pytest.approx(-35.0, abs=1.0)
    _, meta = read_table(out / "speed.parquet", "speed")
    assert "not independent" in meta["provenance"]["speed"]
    basic = next(r for r in metrics["metrics"] if r["algorithm"] == "basic")
    # The run's drawn start-heading and IMU-mounting errors (issue #16) remain: a few metres.
    assert basic["position_error_mean_m"] < 8.0


def test_streams_that_do_not_overlap_are_refused_with_both_spans():
    from pipeline.stages.condition import condition_signals

    t = np.arange(0, 60_000_000_000, 10_000_000, dtype=np.int64)
    z = np.zeros(t.size)
    imu = {"t_ns": t, **{f"gyro_{a}": z for a in "xyz"}, **{f"accel_{a}": z for a in "xyz"}}
    spd = {"t_ns": t + 3_600_000_000_000, "speed_mps": np.full(t.size, 5.0)}  # an hour off
    params = {"lowpass": {"order": 4, "cutoff_hz": 3.0}, "stationary": {}, "bias": "auto"}
    with pytest.raises(ValueError, match=r"overlaps the IMU stream .* for 0\.0 s of its 60\.0 s"):
        condition_signals(imu, spd, None, params, 0.32)


def test_corners_of_a_smooth_survey_are_found(tmp_path):
    """A rounded block sampled in 1° arcs has no vertex turning 45°, but four corners."""
    from pipeline.campaign import SurveyedPolyline
    from pipeline.core.geometry import RoundedRectangle

    rr = RoundedRectangle(167.0, 124.0, 7.3, 10.0)
    pts = rr.centreline("cw", max_step_deg=1.0).points  # (north, east)
    pts = np.vstack([pts, pts[:1]])  # a last row repeating the first closes the ring
    csv = tmp_path / "smooth.csv"
    csv.write_text("east_m,north_m\n" + "\n".join(f"{e:.4f},{n:.4f}" for n, e in pts) + "\n")
    found = SurveyedPolyline(str(csv), 7.3).corners()
    assert found.shape == (4, 2)
    sharp = rr.corners()
    # Each found corner lies at its fillet's middle, r(√2 − 1) ≈ 4.14 m from the sharp corner.
    d = np.hypot(*(found[:, None, :] - sharp[None, :, :]).transpose(2, 0, 1))
    np.testing.assert_allclose(d.min(axis=1), 10.0 * (np.sqrt(2) - 1), atol=0.3)
    assert sorted(d.argmin(axis=1).tolist()) == [0, 1, 2, 3]


def test_a_wgs84_survey_shares_the_gnss_frame(tmp_path):
    from pipeline.campaign import survey_from_config

    east = np.array([0.0, 100.0, 100.0, 0.0, 0.0])
    north = np.array([0.0, 0.0, 50.0, 50.0, 0.0])
    lat, lon, _ = enu_to_geodetic(np.column_stack([east, north, np.zeros(5)]), *ORIGIN)
    gj = tmp_path / "road.geojson"
    coords = [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)]
    gj.write_text(json.dumps({"type": "LineString", "coordinates": coords}))
    s = survey_from_config(
        {
            "type": "file",
            "path": str(gj),
            "crs": "wgs84",
            "gnss_origin": list(ORIGIN),
            "road_width_m": 6.0,
        }
    )
    p = np.asarray(s.centreline().points)
    np.testing.assert_allclose(np.sort(p[:, 1]), np.sort(east[:4]), atol=1e-3)  # east
    np.testing.assert_allclose(np.sort(p[:, 0]), np.sort(north[:4]), atol=1e-3)  # north
    with pytest.raises(ValueError, match="gnss_origin"):
        survey_from_config({"type": "file", "path": str(gj), "crs": "wgs84"})


def test_non_finite_samples_are_dropped_at_ingest_and_do_not_spread(sim_log, tmp_path):
    """One NaN gyro sample and one NaN speed would spread through the zero-phase filter (one NaN
    speed turned 6603 of 8417 filtered speeds NaN); they are dropped and counted at ingest."""
    log = tmp_path / "nan.mcap"
    faulted_log(sim_log, log)
    from pipeline.io.mcap import read_topics, TopicRequest  # noqa: I001

    imu, spd, fix = read_topics(
        log,
        [
            TopicRequest("/phone/imu", None, "header", ["angular_velocity", "linear_acceleration"]),
            TopicRequest("/bike/speed", None, "header", ["linear"]),
            TopicRequest(
                "/phone/fix", None, "header", ["status", "latitude", "longitude", "altitude"]
            ),
        ],
    )
    g = imu.columns["angular_velocity"].copy()
    g[500, 2] = np.nan
    a = imu.columns["linear_acceleration"].copy()
    a[900, 0] = np.inf
    u = spd.columns["linear"].copy()
    u[300, 0] = np.nan
    bad = tmp_path / "nan2.mcap"
    write_ros2_mcap(
        bad,
        [
            Channel(
                "/phone/imu",
                "sensor_msgs/msg/Imu",
                cdr.encode(
                    "sensor_msgs/msg/Imu",
                    stamp_ns=imu.t_ns,
                    angular_velocity=g,
                    linear_acceleration=a,
                ),
                imu.t_ns,
            ),
            Channel(
                "/bike/speed",
                "geometry_msgs/msg/TwistStamped",
                cdr.encode(
                    "geometry_msgs/msg/TwistStamped",
                    stamp_ns=spd.t_ns,
                    linear=u,
                    angular=np.zeros_like(u),
                ),
                spd.t_ns,
            ),
            Channel(
                "/phone/fix",
                "sensor_msgs/msg/NavSatFix",
                cdr.encode(
                    "sensor_msgs/msg/NavSatFix",
                    stamp_ns=fix.t_ns,
                    status=fix.columns["status"],
                    latitude=fix.columns["latitude"],
                    longitude=fix.columns["longitude"],
                    altitude=fix.columns["altitude"],
                ),
                fix.t_ns,
            ),
        ],
    )
    _, qa, _, metrics, out = _run_stages(bad, tmp_path)
    assert qa["imu"]["non_finite_dropped"] == 2
    assert qa["speed"]["non_finite_dropped"] == 1
    sig, _ = read_table(out / "signals.parquet", "signals")
    assert all(np.isfinite(sig[k]).all() for k in ("speed_mps", "gyro_z", "accel_x"))
    assert any(r["algorithm"] == "basic" for r in metrics["metrics"])


def test_rest_with_an_idling_engine_is_found_by_the_adaptive_threshold():
    """An engine idling through a stop shakes the gyro above the fixed 0.05 rad/s (after the
    3 Hz low-pass): the fixed threshold finds no rest, the idle-floor threshold does."""
    from pipeline.stages.condition import condition_signals

    rng = np.random.default_rng(4)
    fs = 100.0
    t_s = np.arange(0, 60, 1 / fs)
    t = (t_s * 1e9).astype(np.int64)
    moving = t_s > 20
    u = np.where(moving, np.minimum((t_s - 20) * 2, 8.0), 0.0)
    # Idle shake: band-limited (≤ 2 Hz, it passes the low-pass), ≈ 0.03 rad/s RMS per axis.
    shake = np.column_stack(
        [
            sum(
                0.02 * np.sin(2 * np.pi * f * t_s + p)
                for f, p in zip(rng.uniform(0.5, 2, 4), rng.uniform(0, 6, 4), strict=True)
            )
            for _ in range(3)
        ]
    )
    bias = np.array([0.004, -0.003, 0.012])
    turn = np.where(moving, 0.2 * np.sin(0.3 * t_s), 0.0)
    gyro = (
        shake * np.where(moving, 1.5, 1.0)[:, None]
        + bias
        + np.column_stack([0 * t_s, 0 * t_s, turn])
    )
    imu = {"t_ns": t, **{f"gyro_{a}": gyro[:, i] for i, a in enumerate("xyz")}}
    imu |= {"accel_x": 0 * t_s, "accel_y": 0 * t_s, "accel_z": np.full(t.size, -9.81)}
    spd = {"t_ns": t[::2], "speed_mps": u[::2]}
    base = {
        "lowpass": {"order": 4, "cutoff_hz": 3.0},
        "bias": "interpolated",
        "speed_source": "circuit",
    }
    fixed = {
        **base,
        "stationary": {
            "speed_threshold_mps": 0.05,
            "gyro_threshold_rad_s": 0.05,
            "min_duration_s": 3.0,
            "trim_s": 0.5,
            "max_start_s": 5.0,
        },
    }
    with pytest.raises(ValueError, match="has none"):
        condition_signals(imu, spd, None, fixed, 0.32)
    adaptive = {**fixed, "stationary": {**fixed["stationary"], "adaptive_gyro_threshold": True}}
    _, summary = condition_signals(imu, spd, None, adaptive, 0.32)
    (a, b), *_ = summary["stationary_intervals_s"]
    assert a < 2.0 and b > 15.0
    # The bias over a rest full of zero-mean shake is still the bias.
    assert summary["gyro_bias_rad_s"][0][2] == pytest.approx(bias[2], abs=0.01)


def test_init_leaves_out_a_log_it_cannot_read_and_says_so(sim_log, tmp_path):
    import yaml

    from pipeline.init_campaign import init_campaign

    good = tmp_path / "good.mcap"
    faulted_log(sim_log, good)
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)  # the magic, then nothing readable
    text = init_campaign([str(good), str(bad)], str(tmp_path / "c.yaml"), echo=lambda s: None)
    cfg = yaml.safe_load(text)
    assert list(cfg["runs"]) == ["good"]
    assert "Logs left out" in text and "bad.mcap" in text
    with pytest.raises(ValueError, match="no log could be used"):
        init_campaign([str(bad)], None, echo=lambda s: None)


def _synthetic_imu(bias_z: float, seconds: float = 60.0):
    t_s = np.arange(0, seconds, 0.01)
    t = (t_s * 1e9).astype(np.int64)
    z = np.zeros(t.size)
    imu = {"t_ns": t, "gyro_x": z, "gyro_y": z, "gyro_z": np.full(t.size, bias_z)}
    imu |= {"accel_x": z, "accel_y": z, "accel_z": np.full(t.size, -9.81)}
    spd = {"t_ns": t[::2], "speed_mps": np.where(t_s[::2] > 5, 6.0, 0.0)}
    return imu, spd


@pytest.mark.parametrize(
    ("bias", "expected_z"),
    [
        ({"method": "fixed", "value_rad_s": 0.02}, 0.02),
        ({"method": "window", "t_s": [10.0, 20.0]}, 0.013),  # the log's own mean there
        ("none", 0.0),
    ],
)
def test_explicit_bias_choices(bias, expected_z):
    from pipeline.stages.condition import condition_signals

    imu, spd = _synthetic_imu(0.013)
    params = {"lowpass": {"order": 4, "cutoff_hz": 3.0}, "bias": bias, "speed_source": "circuit"}
    params["stationary"] = {
        "speed_threshold_mps": 0.05,
        "gyro_threshold_rad_s": 0.05,
        "min_duration_s": 3.0,
        "trim_s": 0.5,
        "max_start_s": 5.0,
    }
    cols, summary = condition_signals(imu, spd, None, params, 0.32)
    assert summary["gyro_bias_rad_s"][2] == pytest.approx(expected_z, abs=1e-9)
    np.testing.assert_allclose(cols["gyro_z"][500:-500], 0.013 - expected_z, atol=1e-9)


def test_a_run_may_name_its_own_survey():
    from pipeline.runs import run_survey

    cfg = {
        "survey": {"type": "rectangle", "length_m": 167.0},
        "ingest": {"gnss_origin": [57.0, 12.0, 0.0]},
        "runs": {"a": {}, "b": {"survey": {"type": "file", "path": "b.csv", "crs": "wgs84"}}},
    }
    assert run_survey(cfg, "a")["length_m"] == 167.0
    own = run_survey(cfg, "b")
    assert own["path"] == "b.csv" and own["gnss_origin"] == [57.0, 12.0, 0.0]


def test_speed_scale_against_gnss_is_estimated(sim_log, tmp_path, default_config):
    """The logged speed reads 3 % high: QA reports reference / speed ≈ 1 / 1.03."""
    log = tmp_path / "scaled.mcap"
    spd = sim_log["speed"]
    scaled = {
        **sim_log,
        "speed": type(spd)(
            {**spd.columns, "linear": spd.columns["linear"] * 1.03},
            spd.t_ns,
            spd.schema_name,
            spd.topic,
            spd.stats,
        ),
    }
    faulted_log(scaled, log)
    _, _, cond, _, _ = _run_stages(log, tmp_path)
    # The simulated circuit already reads (1 + ε) high, ε its drawn calibration error (issue #16).
    from pipeline.campaign_sim import draw_run

    eps = draw_run(default_config["runs"]["cw1"], default_config["simulation"])[
        "speed_calibration_error"
    ]
    expect = 1 / (1.03 * (1 + eps))
    assert cond["speed_check"]["scale_reference_over_speed"] == pytest.approx(expect, abs=0.005)


def test_best_lambda_flags_the_grid_edge_and_cross_validates():
    from pipeline.report.lambda_optima import best_lambda, best_lambda_cv

    lam = np.round(np.arange(0.8, 1.61, 0.1), 2)
    sweep = {"lambda": [], "run": [], "direction": [], "obj": []}
    for r, best in (("a", 1.6), ("b", 1.6), ("c", 1.1)):  # a and b want more than the grid has
        for x in lam:
            sweep["lambda"].append(float(x))
            sweep["run"].append(r)
            sweep["direction"].append("cw")
            sweep["obj"].append(float((x - best) ** 2))
    rows = {b["scope"]: b for b in best_lambda(sweep, "obj")}
    assert rows["run a"]["on_grid_edge"] and not rows["run c"]["on_grid_edge"]
    cv = {c["held_out"]: c for c in best_lambda_cv(sweep, "obj")}
    # Held out, run c gets the λ the others want (1.6), not its own 1.1.
    assert cv["c"]["lambda_from_others"] == pytest.approx(1.6)
    assert cv["c"]["objective_held_out"] > cv["c"]["objective_own_best"]


def test_score_window_keeps_the_first_seconds_and_metres():
    from pipeline.stages.score import score_window

    t = np.arange(0, 200_000_000_000, 10_000_000, dtype=np.int64)  # 200 s at 100 Hz
    u = np.full(t.size, 5.0)
    cols = {"t_ns": t, "x_m": 5.0 * t * 1e-9, "y_m": 0 * u, "speed_mps": u}
    w = score_window(cols, {"max_s": 100.0})
    assert (w["t_ns"][-1] - w["t_ns"][0]) * 1e-9 == pytest.approx(100.0)
    w = score_window(cols, {"max_m": 250.0})
    assert w["x_m"][-1] == pytest.approx(250.0, abs=0.05)
    assert score_window(cols, {}) is cols


def test_an_accelerometer_reporting_acceleration_is_caught_by_the_turns(sim_log, tmp_path):
    """A logger writing acceleration (−g at rest) instead of specific force: levelling alone
    would turn the frame upside down and mirror every turn; the reference's turns flip it back."""
    log = tmp_path / "minus_g.mcap"
    faulted_log(sim_log, log, accel_sign=-1.0)
    _, qa, _, metrics, _ = _run_stages(log, tmp_path)
    assert qa["mounting"]["up_axis_check"].startswith("flipped")
    basic = next(r for r in metrics["metrics"] if r["algorithm"] == "basic")
    # The run's drawn speed-calibration and start-heading errors (issue #16) remain.
    assert basic["position_error_mean_m"] < 8.0


def test_a_placeholder_forward_accelerometer_is_named_as_simplifieds_cause():
    """A logger that writes 0 for an accelerometer axis it does not have: the Simplified path
    (accelerometer speed, Fig. 11) is skipped for that reason, not as a path that never moves."""
    from pipeline.core.navigate import Pose2D
    from pipeline.stages.condition import condition_signals
    from pipeline.stages.navigate import navigate_variant

    imu, spd = _synthetic_imu(0.0)  # accel_x and accel_y are 0 throughout: placeholders
    params = {"lowpass": {"order": 4, "cutoff_hz": 3.0}, "bias": "auto", "speed_source": "circuit"}
    params["stationary"] = {
        "speed_threshold_mps": 0.05,
        "gyro_threshold_rad_s": 0.05,
        "min_duration_s": 3.0,
        "trim_s": 0.5,
        "max_start_s": 5.0,
    }
    cols, summary = condition_signals(imu, spd, None, params, 0.32)
    assert summary["stationary_intervals_s"], "the log has a rest: that is not the cause"
    assert "placeholder" in summary["speed_accel"] and "x, y" in summary["speed_accel"]
    assert np.isnan(cols["speed_accel_mps"]).all()
    nav = {"max_roll_deg": 60.0, "simplified_speed": "accel"}
    with pytest.raises(ValueError, match="forward axis is constant") as e:
        navigate_variant("simplified", cols, Pose2D(0, 0, 0), nav, None, summary["speed_accel"])
    assert "never moves" not in str(e.value)
    # A forward axis that measures something: no reason, an accelerometer speed.
    rng = np.random.default_rng(1)
    imu["accel_x"] = rng.normal(0.0, 0.02, imu["t_ns"].size)
    cols, summary = condition_signals(imu, spd, None, params, 0.32)
    assert "speed_accel" not in summary and np.isfinite(cols["speed_accel_mps"]).all()
