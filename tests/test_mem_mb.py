"""resources: mem_mb from the run's size (pipeline.workflow.mem_mb): the default campaign keeps
the values it declared, long or fast-sampled runs declare more."""

from __future__ import annotations

import copy
from pathlib import Path
from types import SimpleNamespace

import pytest

from pipeline.config import load_config
from pipeline.workflow import MEM_MODEL, mem_mb, run_samples, simulated_duration_s

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cfg() -> dict:
    return load_config(ROOT / "config" / "config.yaml")


CAMPAIGN_RULES = {
    "sweep_campaign",
    "lambda_table",
    "report_montage",
    "report_campaign",
    "archive",
    "model_tracking",
    "error_analysis",
}


def test_default_campaign_declares_the_floor(cfg: dict) -> None:
    for rule, (floor, *_) in MEM_MODEL.items():
        if rule in CAMPAIGN_RULES:  # no run wildcard: all the campaign's runs
            assert mem_mb(cfg, rule)(SimpleNamespace()) == floor, rule
            continue
        for run in cfg["runs"]:
            assert mem_mb(cfg, rule)(SimpleNamespace(run=run)) == floor, (rule, run)


def test_simulated_duration_close_to_the_simulator(cfg: dict) -> None:
    # cw1 of the default campaign: 16 609 IMU samples at 100 Hz (166.1 s, its signals table).
    assert simulated_duration_s(cfg, "cw1") == pytest.approx(166.08, rel=0.1)
    imu, truth = run_samples(cfg, "cw1")
    assert imu == pytest.approx(0.016609, rel=0.1)
    assert truth == pytest.approx(10 * imu)


def test_long_fast_run_declares_more(cfg: dict) -> None:
    big = copy.deepcopy(cfg)
    big["simulation"]["imu_rate_hz"] = 500.0
    big["runs"]["cw2"]["simulate"]["laps"] = 1.75 * 20 / 2.8  # about 20 min
    wc = SimpleNamespace(run="cw2")
    for rule in ("simulate", "navigate", "sweep_run"):
        assert mem_mb(big, rule)(wc) >= mem_mb(cfg, rule)(wc)
    # the measurement of a 20-minute run at 500 Hz: simulate peaked at 1.9 GB
    assert mem_mb(big, "simulate")(wc) >= 1900
    # campaign-level rules add up their runs; the simulation-only ones do not depend on them
    assert mem_mb(big, "model_tracking")(SimpleNamespace()) == MEM_MODEL["model_tracking"][0]


def test_logged_run_from_file_size(cfg: dict, tmp_path: Path) -> None:
    log = tmp_path / "a.mcap"
    log.write_bytes(b"\0" * 2_000_000)
    c = copy.deepcopy(cfg)
    c["runs"] = {"a": {"direction": "cw", "input": str(log), "start": {"along_m": 0.0}}}
    imu, truth = run_samples(c, "a")
    assert imu == pytest.approx(2e6 / 200.0 / 1e6) and truth == 0.0
