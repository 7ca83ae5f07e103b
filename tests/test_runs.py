"""Run facts (pipeline.runs): each run's raw inputs and format, from the config alone."""

from __future__ import annotations

from pipeline.runs import SIMULATED_DIR, companion_log, run_format, run_index, run_inputs


def _config() -> dict:
    return {
        "runs": {
            "sim": {"simulate": {"laps": 1}},
            "simx": {"simulate": {"format": "crossbow"}},
            "real": {"input": "raw/a.mcap"},
            "xbow": {"input": "raw/b.xbow", "format": "crossbow", "companion_log": "raw/b.csv"},
        }
    }


def test_formats_and_inputs() -> None:
    cfg = _config()
    assert [run_format(r) for r in cfg["runs"].values()] == ["mcap", "crossbow", "mcap", "crossbow"]
    assert run_inputs(cfg, "sim") == {"log": f"{SIMULATED_DIR}/sim.mcap"}
    assert run_inputs(cfg, "simx") == {
        "log": f"{SIMULATED_DIR}/simx.xbow",
        "companion": f"{SIMULATED_DIR}/simx.companion.csv",
    }
    assert run_inputs(cfg, "real") == {"log": "raw/a.mcap"}
    assert run_inputs(cfg, "xbow") == {"log": "raw/b.xbow", "companion": "raw/b.csv"}
    assert companion_log(cfg, "xbow") == "raw/b.csv"
    assert run_index(cfg, "real") == 2
