"""The stage registry: every stage declared once, every Snakefile call names a declared stage,
and each stage's parameters come from the config keys it declares."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pipeline.errors import ConfigError
from pipeline.stages.registry import STAGE_MODULES, Param, stage, stage_params

ROOT = Path(__file__).resolve().parents[1]
NOT_STAGES = {"init", "budget", "inspect", "archive"}


def test_every_stage_declared_where_the_registry_says() -> None:
    for name in STAGE_MODULES:
        s = stage(name)
        assert s.name == name and s.help and callable(s.call)


def test_snakefile_calls_declared_stages() -> None:
    calls = set(re.findall(r'"motonav ([a-z-]+)', (ROOT / "Snakefile").read_text()))
    assert calls, "no motonav call found in the Snakefile"
    assert calls - NOT_STAGES <= set(STAGE_MODULES)


def test_params_come_from_the_declared_keys(default_config) -> None:
    run = next(iter(default_config["runs"]))
    p = stage_params(default_config, "condition", run)
    assert p == {
        "condition": default_config["condition"],
        "wheel_radius_m": default_config["ingest"]["wheel_radius_m"],
    }
    assert stage_params(default_config, "error-analysis", None) == default_config["error_analysis"]
    with pytest.raises(ConfigError, match="give --run"):
        stage_params(default_config, "score", None)


def test_wrong_type_refused() -> None:
    with pytest.raises(ConfigError, match="wheel_radius_m must be float"):
        Param("wheel_radius_m", float, "ingest.wheel_radius_m").check("condition", "0.3")
    Param("wheel_radius_m", float, "x").check("condition", 1)  # JSON's 1 for 1.0 is fine
