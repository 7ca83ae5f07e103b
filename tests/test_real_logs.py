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

from pipeline.config import stage_params
from pipeline.io import cdr
from pipeline.io.geodesy import enu_to_geodetic
from pipeline.io.mcap_ros2 import Channel, read_topic, write_ros2_mcap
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
    acc = imu.columns["linear_acceleration"][keep_imu] @ r_sensor_from_flu.T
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

    from pipeline.init_campaign import init_campaign, schema_path
    from pipeline.stages.condition import condition_run
    from pipeline.stages.ingest import ingest
    from pipeline.stages.navigate import navigate_run, variants
    from pipeline.stages.score import score_paths

    text = cfg_text or init_campaign([str(log)], str(tmp_path / "c.yaml"), echo=lambda s: None)
    cfg = yaml.safe_load(text)
    validate(cfg, str(schema_path()))
    rid = next(iter(cfg["runs"]))
    out = tmp_path / "r"
    p = stage_params(cfg, "ingest", rid)
    ingest(str(log), out, p["ingest"], p["run"])
    c = stage_params(cfg, "condition", rid)
    condition_run(
        out / "imu.parquet",
        out / "speed.parquet",
        out / "signals.parquet",
        out / "condition.json",
        c["condition"],
        out / "wheel_ticks.parquet",
        c["wheel_radius_m"],
        out / "reference.parquet",
    )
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
    assert basic["position_error_mean_m"] < 3.0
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
    assert basic["position_error_mean_m"] < 3.0
