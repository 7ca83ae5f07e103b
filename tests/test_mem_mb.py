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
    # The 1-hour 1 kHz run of #19 item 5 (3.6 M IMU and truth samples) peaked at 1780 MB in
    # simulate and 784 MB in navigate: what the rules declare for it must cover that.
    hour = copy.deepcopy(cfg)
    hour["simulation"]["imu_rate_hz"] = 1000.0
    hour["runs"]["cw2"]["simulate"]["laps"] = 1.75 * 60 / 2.8
    assert mem_mb(hour, "simulate")(wc) >= 1780
    assert mem_mb(hour, "navigate")(wc) >= 784
    # campaign-level rules add up their runs; the simulation-only ones do not depend on them
    assert mem_mb(big, "model_tracking")(SimpleNamespace()) == MEM_MODEL["model_tracking"][0]


def test_logged_run_from_file_size(cfg: dict, tmp_path: Path) -> None:
    log = tmp_path / "a.mcap"
    log.write_bytes(b"\0" * 2_000_000)
    c = copy.deepcopy(cfg)
    c["runs"] = {"a": {"direction": "cw", "input": str(log), "start": {"along_m": 0.0}}}
    imu, truth = run_samples(c, "a")
    assert imu == pytest.approx(2e6 / 200.0 / 1e6) and truth == 0.0


def test_unmeasured_rule_declares_the_default_floor(default_config):
    """A new rule needs no MEM_MODEL entry to run: it declares the default floor."""
    from pipeline.workflow import DEFAULT_MEM_MODEL

    assert mem_mb(default_config, "a_new_stage")(SimpleNamespace()) == DEFAULT_MEM_MODEL[0]
