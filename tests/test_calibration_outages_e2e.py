"""Issue #27 acceptance on a simulated field log: a speed that reads 3 % high and a 1 Hz GNSS,
through ``motonav init`` and the stages ingest → condition → calibrate → outages → score.

The log comes from :mod:`pipeline.field_log` (no truth topic in it; the simulator draws its
wheel radii, mounting and sensor errors; its own speed-calibration draw is off, so the speed's
error is the 3 % put on). ``init`` on one log calibrates
on the first 30 s of motion (split window) and scores only what follows. The truth of the
speed scale is the true distance over the logged distance over the calibration's own span.
"""

from __future__ import annotations

import copy
import json

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from _campaigns import ingest_and_condition

from pipeline.config import stage_params
from pipeline.field_log import FieldLogDraws, field_log, write_field_log
from pipeline.io.tables import read_table

SCALE_ERROR = 0.03


@pytest.fixture(scope="module")
def ride(default_config, tmp_path_factory):
    from snakemake.utils import validate

    from pipeline.config import schema_path
    from pipeline.init_campaign import init_campaign
    from pipeline.stages.calibrate import calibrate_run
    from pipeline.stages.outages import outages_run

    cfg0 = default_config
    run = copy.deepcopy(cfg0["runs"]["cw1"])
    # A weave along a straight road (turns both ways, 1.1 km): the displacement over an outage is
    # its distance, so a scale error is an along-track error of its full size. (Round a block,
    # 60 s cover three corners and the displacement is a third of the distance: the scale then
    # moves the end by a third as much.)
    run["simulate"].update(route="weave", amplitude_m=4.0, wavelength_m=80.0, laps=14.0)
    draws = FieldLogDraws(
        speed_scale=1.0 + SCALE_ERROR, gnss_rate_hz=1.0, gnss_noise_m=0.5, gnss_noise_tau_s=20.0
    )
    # The simulator's own speed-circuit calibration draw is switched off, so the log's speed
    # error is the 3 % put on (and the leaned wheel's few tenths of a per cent in corners).
    sim = copy.deepcopy(cfg0["simulation"])
    sim["draws"]["speed_calibration_sigma"] = 0.0
    log = field_log(run, cfg0["survey"], sim, draws)
    tmp = tmp_path_factory.mktemp("cal")
    src = tmp / "ride.mcap"
    write_field_log(src, log)
    cfg = yaml.safe_load(init_campaign([str(src)], str(tmp / "c.yaml"), echo=lambda s: None))
    validate(cfg, str(schema_path()))
    rid = next(iter(cfg["runs"]))
    out = tmp / "r"
    ingest_and_condition(cfg, rid, src, out)
    k = stage_params(cfg, "calibrate", rid)
    calibrate_run(
        [f"{rid}:{out / 'signals.parquet'}:{out / 'reference.parquet'}"],
        out / "calibration.json",
        rid,
        k["runs"],
        k,
    )
    o = stage_params(cfg, "outages", rid)
    outages_run(
        str(out / "imu.parquet"),
        str(out / "speed.parquet"),
        str(out / "signals.parquet"),
        str(out / "reference.parquet"),
        str(out / "calibration.json"),
        out / "outages.parquet",
        rid,
        o["outages"],
        o["navigate"],
    )
    return {
        "cfg": cfg,
        "rid": rid,
        "out": out,
        "log": log,
        "cal": json.loads((out / "calibration.json").read_text()),
        "outages": read_table(out / "outages.parquet", "outages")[0],
    }


def _true_scale_over(log, spans) -> float:
    """True distance / logged distance over the calibration spans (speed on its content clock)."""
    tr = log.trajectory
    t = tr["t_ns"]
    sel = np.zeros(t.size, bool)
    for a, b in spans:
        sel |= (t >= a) & (t <= b)
    ts = log.speed["t_ns"] + log.truth["speed_offset_ns"]
    u = np.interp(t.astype(np.float64), ts.astype(np.float64), log.speed["speed_mps"])
    moving = sel & (tr["speed"] > 1.5) & (u > 1.0)
    return float(tr["speed"][moving].sum() / u[moving].sum())


def test_init_turns_calibration_on_and_splits_a_lone_log_by_window(ride):
    cal = ride["cfg"]["calibration"]
    assert cal["split"] == "window" and "speed_scale" in cal["fit"]
    c = ride["cal"]
    assert c["applied"] and c["split"] == "window" and c["calibration_spans_ns"]


def test_the_calibrated_speed_scale_holds_the_truth_within_its_sigma(ride):
    c = ride["cal"]["speed_scale"]
    truth = _true_scale_over(ride["log"], ride["cal"]["calibration_spans_ns"])
    # The 3 % put on, and the leaned wheel's reading in corners: the truth is near 1/1.03.
    assert truth == pytest.approx(1 / (1 + SCALE_ERROR), abs=0.005)
    assert c["sigma"] is not None and 0 < c["sigma"] < 0.01
    assert abs(c["value"] - truth) <= 2 * c["sigma"]


def test_the_60_s_outage_error_falls_by_what_the_scale_error_predicts(ride):
    """Uncalibrated, the path runs ahead by (1/k − 1)·D over an outage of reference distance D
    (k the true scale, ≈ 1/1.03): about 3 % of the ~460 m of a 60 s outage at 7.8 m/s, 14 m.
    Calibrated, that part goes. The test asks the along-track end error to fall by that
    prediction within ±25 % (median over the scored outages), the end error itself to fall by
    at least half of it (the cross-track error, from the heading, adds in quadrature and is
    the same both ways), and no outage it scores to overlap the calibration's samples."""
    o = ride["outages"]
    sc = np.asarray(o["scored"], bool) & (o["outage_s"] == 60.0)
    var = np.asarray(o["variant"])
    cal, unc = sc & (var == "basic"), sc & (var == "basic-uncalibrated")
    assert cal.sum() >= 3 and cal.sum() == unc.sum()
    assert (o["t_start_ns"][cal] == o["t_start_ns"][unc]).all()
    spans = ride["cal"]["calibration_spans_ns"]
    assert (o["t_start_ns"][cal] > spans[-1][1]).all()
    k = _true_scale_over(ride["log"], spans)
    tr = ride["log"].trajectory
    dist = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(tr["x"]), np.diff(tr["y"])))])
    d60 = np.interp(o["t_end_ns"][cal], tr["t_ns"], dist) - np.interp(
        o["t_start_ns"][cal], tr["t_ns"], dist
    )
    predicted = (1 / k - 1) * np.median(d60)
    assert predicted > 8.0
    along_drop = np.median(o["along_track_m"][unc] - o["along_track_m"][cal])
    assert along_drop == pytest.approx(predicted, rel=0.25)
    # Uncalibrated runs ahead by about the prediction; calibrated by much less.
    assert np.median(o["along_track_m"][unc]) == pytest.approx(predicted, rel=0.3)
    assert abs(np.median(o["along_track_m"][cal])) < 0.3 * predicted
    drop = np.median(o["error_m"][unc]) - np.median(o["error_m"][cal])
    assert drop > 0.5 * predicted


def test_a_residual_gyro_bias_within_its_sigma_is_recorded_not_applied(ride):
    """init fits the lone log's residual yaw-gyro bias too; where it is not told apart from
    zero by 2σ, calibrate keeps it with its ± and a reason, and navigate does not apply it."""
    b = ride["cal"].get("gyro_bias_rad_s")
    assert b is not None and b["sigma"] > 0
    assert b["applied"] == (abs(b["value"]) > 2 * b["sigma"])
    if not b["applied"]:
        assert "2σ" in b["reason"]


def test_the_baselines_are_in_the_table_and_basic_beats_them_at_30_s(ride):
    o = ride["outages"]
    sc = np.asarray(o["scored"], bool) & (o["outage_s"] == 30.0)
    var = np.asarray(o["variant"])

    def p95(v: str) -> float:
        return float(np.percentile(o["error_m"][sc & (var == v)], 95))

    assert p95("basic") < p95("constant_velocity")
    assert p95("basic") < p95("naive")


def test_the_sweep_scores_the_calibrated_path_on_the_scored_samples_only(ride, tmp_path):
    """The sweep's Basic row at navigate's λ is the path the navigate stage writes, scored as the
    score stage scores it: calibrated, with the calibration's samples left out. Uncalibrated,
    the same row scores worse (the 3 % speed error)."""
    from pipeline.stages.navigate import navigate_run
    from pipeline.stages.score import score_paths
    from pipeline.stages.sweep import sweep_run

    cfg, rid, out = ride["cfg"], ride["rid"], ride["out"]
    n = stage_params(cfg, "navigate", rid)
    nav = {**n["navigate"], "algorithms": ["basic"], "roll_models": []}
    lam = float(nav["lambda"])
    navigate_run(
        out / "signals.parquet",
        out / "reference.parquet",
        {"basic": tmp_path / "path_basic.parquet"},
        n["run"],
        n["survey"],
        nav,
        out / "wheel_ticks.parquet",
        out / "calibration.json",
    )
    sc = stage_params(cfg, "score", rid)
    score_paths(
        {"basic": tmp_path / "path_basic.parquet"},
        out / "reference.parquet",
        tmp_path / "metrics.json",
        rid,
        sc["run"],
        sc["survey"],
        nav,
        sc["score"],
        out / "calibration.json",
        None,
    )
    scored = next(
        r
        for r in json.loads((tmp_path / "metrics.json").read_text())["metrics"]
        if r["algorithm"] == "basic"
    )
    s = stage_params(cfg, "sweep", rid)
    sweep = {**s["sweep"], "lambda": {"start": lam, "stop": lam, "step": 0.01}, "cutoff_hz": []}
    sweep |= {"algorithms": ["basic"], "fused_crossover_hz": [0.1]}
    tables = {k: out / f"{k}.parquet" for k in ("imu", "speed", "wheel_ticks", "reference")}
    errors = {}
    for name, cal in (("calibrated", out / "calibration.json"), ("uncalibrated", None)):
        sweep_run(
            tables,
            tmp_path / f"sweep_{name}.parquet",
            rid,
            s["run"],
            s["survey"],
            nav,
            sweep,
            s["condition"],
            s["wheel_radius_m"],
            s["score"],
            s["outages"],
            cal,
        )
        t = pq.read_table(tmp_path / f"sweep_{name}.parquet").to_pydict()
        t = {k: np.asarray(v) for k, v in t.items()}
        row = (t["algorithm"] == "basic") & (t["roll_model"] == "pendulum")
        errors[name] = float(t["position_error_mean_m"][row][0])
    assert errors["calibrated"] == pytest.approx(scored["position_error_mean_m"], rel=1e-9)
    assert errors["uncalibrated"] > errors["calibrated"] + 1.0
