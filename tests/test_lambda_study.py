"""The λ study: in-memory runs equal the pipeline's, and λ* returns to the tyre λ with the effects off."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from pipeline.campaign import tyre_lambda
from pipeline.config import stage_params
from pipeline.io.tables import read_table
from pipeline.stages.in_memory import simulate_signals


def _short(cfg: dict, runs: tuple[str, ...], laps: float = 1.1) -> dict:
    c = copy.deepcopy(cfg)
    c["runs"] = {r: c["runs"][r] for r in runs}
    for r in runs:
        c["runs"][r]["simulate"].update(laps=laps, rest_start_s=8.0, rest_end_s=5.0)
    return c


def test_in_memory_run_is_the_pipeline_run(tmp_path, default_config) -> None:
    """simulate → MCAP → ingest → condition gives the same signals as the in-memory path."""
    from pipeline.stages.condition import condition_run
    from pipeline.stages.ingest import ingest_mcap
    from pipeline.stages.simulate import simulate_run

    cfg = _short(default_config, ("ccw2",), laps=0.4)
    p = stage_params(cfg, "simulate", "ccw2")
    mcap = tmp_path / "r.mcap"
    simulate_run(mcap, "ccw2", p["run"], p["survey"], p["simulation"], p["topics"], p["t0_ns"])
    ingest_mcap(mcap, tmp_path, cfg["ingest"])
    c = stage_params(cfg, "condition", "ccw2")
    condition_run(
        tmp_path / "imu.parquet",
        tmp_path / "speed.parquet",
        tmp_path / "sig.parquet",
        tmp_path / "cond.json",
        c["condition"],
        tmp_path / "wheel_ticks.parquet",
        c["wheel_radius_m"],
    )
    disk, _ = read_table(tmp_path / "sig.parquet", "signals")
    mem, _ = simulate_signals(
        p["run"], p["survey"], p["simulation"], cfg["condition"], c["wheel_radius_m"], p["t0_ns"]
    )
    for k in ("t_ns", "speed_mps", "gyro_z", "gyro_x", "accel_y"):
        np.testing.assert_array_equal(mem[k], disk[k], err_msg=k)


@pytest.fixture(scope="module")
def study(tmp_path_factory, default_config) -> dict:
    from pipeline.stages.lambda_study import case_jobs, lambda_study, lambda_study_case

    cfg = _short(default_config, ("cw1", "ccw1"))
    cfg["lambda_study"] = {
        **cfg["lambda_study"], "seeds_per_direction": 3, "lambda_step": 0.01, "cases_per_job": 4,
    }  # fmt: skip
    out = tmp_path_factory.mktemp("study")
    p = stage_params(cfg, "lambda-study", None)
    # As the workflow runs it: the case jobs, each writing its file, then the gather.
    files = []
    for job in case_jobs(p):
        files.append(str(out / f"{job}.json"))
        lambda_study_case(p, job, files[-1])
    lambda_study(p, str(out / "s.json"), str(out / "s.png"), files)
    assert (out / "s.png").stat().st_size > 0
    return {"res": json.loads((out / "s.json").read_text()), "cfg": cfg}


def test_all_effects_off_recovers_the_tyre_lambda(study) -> None:
    """With every modelled effect off the simulated lean is the steady toroidal lean and the
    sensors are ideal, so the best constant is the tyre's tan φ / tan φ₀ at the corners' lateral
    acceleration (the rider's limit), up to the grid step and the corner transitions."""
    res, cfg = study["res"], study["cfg"]
    rows = {r["switched_off"]: r for r in res["decomposition"]["rows"]}
    expected = tyre_lambda(cfg["simulation"], cfg["simulation"]["max_lateral_accel_g"])
    assert rows["all of them"]["lambda_star"] == pytest.approx(expected, abs=0.03)
    assert rows["none (all on)"]["delta_lambda_star"] == 0.0
    # Switching the lean dynamics off moves λ* towards the tyre λ: the lead of the roll over
    # the steady lean is what lowers it (issue #16).
    base = rows["none (all on)"]["lambda_star"]
    assert abs(rows["lean_dynamics"]["lambda_star"] - expected) < abs(base - expected)


def test_sensitivity_and_direction_tables_are_consistent(study) -> None:
    res = study["res"]
    keys = {r["key"] for r in res["sensitivity"]}
    assert {"com_height_m", "crown_radius_rear_m", "speed_scale"} <= keys
    for r in res["sensitivity"]:
        d = r["dlambda_star_per_unit_change"]
        assert d == pytest.approx(
            (r["lambda_star_plus"] - r["lambda_star_minus"]) / (2 * r["relative_change"])
        )
    d = res["direction"]
    assert len(d["lambda_star"]["cw"]) == len(d["lambda_star"]["ccw"]) == 3
    lo, hi = d["bootstrap_95ci"]
    assert lo <= d["difference_cw_minus_ccw"] <= hi
    assert d["exceeds_seed_spread"] == (lo > 0 or hi < 0)


def test_cases_cover_the_study(study, tmp_path) -> None:
    """Every effect, every sensitivity end and every seed run comes from exactly one case, and
    the gather refuses a study with a case missing."""
    from pipeline.stages.lambda_study import MODELLED_EFFECTS, SENSITIVITY, case_ids, lambda_study

    cfg = study["cfg"]
    p = stage_params(cfg, "lambda-study", None)
    ids = case_ids(p)
    assert len(ids) == len(set(ids))
    assert {f"off-{e}" for e in MODELLED_EFFECTS} | {"base", "off-all"} <= set(ids)
    n_sens = sum(2 for _, k, _ in SENSITIVITY if k != "speed_scale")
    assert sum(i.startswith("sens-") for i in ids) == n_sens
    # 3 seeds per direction: one case each way
    assert [i for i in ids if i.startswith("seeds-")] == ["seeds-cw-0", "seeds-ccw-0"]
    rows = {r["switched_off"] for r in study["res"]["decomposition"]["rows"]}
    assert rows == {"none (all on)", "all of them", *MODELLED_EFFECTS}
    # Batched four to a job (the fixture's cases_per_job), every case exactly once, in order.
    from pipeline.stages.lambda_study import case_jobs

    jobs = case_jobs(p)
    assert [k for ks in jobs.values() for k in ks] == ids
    assert all(len(ks) <= 4 for ks in jobs.values()) and len(jobs) == -(-len(ids) // 4)
    assert list(case_jobs({**p, "lambda_study": {**p["lambda_study"], "cases_per_job": 1}})) == ids
    with pytest.raises(ValueError, match="no --case file"):
        lambda_study(p, str(tmp_path / "s.json"), str(tmp_path / "s.png"), [])
    with pytest.raises(ValueError, match="not one of this campaign's"):
        from pipeline.stages.lambda_study import lambda_study_case

        lambda_study_case(p, "off-gravity", str(tmp_path / "x.json"))


def test_seed_templates_fall_back_to_the_first_run_each_way(default_config) -> None:
    from pipeline.stages.lambda_study import Campaign, _template

    cfg = _short(default_config, ("cw3", "ccw2", "ccw3"))
    c = Campaign(stage_params(cfg, "lambda-study", None))
    assert (_template(c, "cw"), _template(c, "ccw")) == ("cw3", "ccw2")  # cw1, ccw1 absent
    cfg["lambda_study"]["seed_templates"] = {"cw": "cw3", "ccw": "ccw3"}
    c = Campaign(stage_params(cfg, "lambda-study", None))
    assert _template(c, "ccw") == "ccw3"
    c.runs = {r: v for r, v in c.runs.items() if v["direction"] == "ccw"}
    assert _template(c, "cw") is None


def _runs(n_cw: int, n_ccw: int, laps: float = 1.5) -> dict:
    runs = {}
    for d, n in (("cw", n_cw), ("ccw", n_ccw)):
        for i in range(n):
            runs[f"{d}{i}"] = {"direction": d, "simulate": {"seed": i, "laps": laps}}
    return runs


def test_study_runs_keeps_a_campaign_within_its_limits_as_it_is() -> None:
    """The default campaign (6 runs, under 2 laps) is re-simulated whole: the same objects."""
    from pipeline.stages.lambda_study import study_runs

    runs = _runs(3, 3)
    out = study_runs(runs, 6, 2.0, {"cw": "cw0", "ccw": "ccw0"})
    assert list(out) == list(runs)
    assert all(out[r] is runs[r] for r in runs)
    assert list(study_runs(runs, 0, 2.0, {})) == list(runs)  # 0: every run


def test_study_runs_caps_count_balanced_with_templates_and_cuts_laps() -> None:
    from pipeline.stages.lambda_study import study_runs

    runs = _runs(48, 48, laps=30.0)
    out = study_runs(runs, 6, 2.0, {"cw": "cw7", "ccw": "nope"})
    assert len(out) == 6
    dirs = [v["direction"] for v in out.values()]
    assert dirs.count("cw") == dirs.count("ccw") == 3
    assert "cw7" in out and "ccw0" in out  # the configured template, else the first that way
    assert {"cw47", "ccw47"} <= set(out)  # evenly spaced: the last of each direction too
    assert all(v["simulate"]["laps"] == 2.0 for v in out.values())
    assert runs["cw7"]["simulate"]["laps"] == 30.0  # the campaign's config is not touched
    # Uneven directions: the larger half goes to the direction with more runs; an odd cap.
    out = study_runs(_runs(10, 2), 5, 2.0, {})
    assert [v["direction"] for v in out.values()].count("ccw") == 2
    assert len(out) == 5
    assert list(out) == sorted(out, key=list(_runs(10, 2)).index)  # config order kept
    with pytest.raises(ValueError, match="max_laps"):
        study_runs(runs, 6, 0.0, {})


def test_study_records_what_it_left_out(default_config) -> None:
    from pipeline.stages.lambda_study import Campaign

    cfg = copy.deepcopy(default_config)
    cfg["lambda_study"]["max_runs"] = 2
    cfg["lambda_study"]["max_laps"] = 1.0
    c = Campaign(stage_params(cfg, "lambda-study", None))
    assert list(c.runs) == ["cw1", "ccw1"]
    assert c.left_out == ["cw2", "cw3", "ccw2", "ccw3"]
    assert all(v["simulate"]["laps"] == 1.0 for v in c.runs.values())
    assert cfg["runs"]["cw1"]["simulate"]["laps"] == 1.70


def test_report_says_when_the_study_left_runs_out() -> None:
    from pipeline.report.html import lambda_study_section

    row = {"switched_off": "none (all on)", "lambda_star": 1.0, "delta_lambda_star": 0.0}
    ls = {
        "decomposition": {"rows": [{**row, "xte_rms_m": 2.0}], "tyre_lambda_0p3g": 1.17},
        "lambda_grid": [0.7, 1.7, 0.005],
        "objective": "mean XTE RMS",
        "sensitivity": [],
        "runs": ["cw000", "ccw001"],
    }
    assert "of the campaign's runs" not in "".join(lambda_study_section(ls))
    ls["runs_left_out"] = {"max_runs": 2, "runs": ["cw002"]}
    ls["laps_cut_to"] = {"max_laps": 2.0, "runs": ["cw000"]}
    text = "".join(lambda_study_section(ls))
    assert "re-simulated 2 of the campaign's runs (cw000, ccw001), at most 2 laps each" in text
