"""Campaign config outside Snakemake: load, validate against ``config/schema.yaml``, select the
parameters each stage needs (the same selection the Snakefile makes)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml


def default_schema_path(config_path: str | Path) -> Path:
    return Path(config_path).resolve().parent / "schema.yaml"


def load_config(path: str | Path, schema: str | Path | None = None) -> dict[str, Any]:
    """Read and validate a config, filling the schema's defaults (as snakemake.utils.validate)."""
    from snakemake.utils import validate

    cfg = yaml.safe_load(Path(path).read_text())
    validate(cfg, str(schema or default_schema_path(path)))
    return copy.deepcopy(cfg)


def run_survey(cfg: dict[str, Any], run_id: str) -> dict[str, Any]:
    """The survey a run is scored on: its own ``runs.<run>.survey``, else the campaign's."""
    survey = cfg["runs"][run_id].get("survey") or cfg["survey"]
    if survey.get("crs") == "wgs84" and not survey.get("gnss_origin"):
        # A WGS-84 survey lives in the GNSS reference's frame: the same origin.
        survey = {**survey, "gnss_origin": cfg["ingest"]["gnss_origin"]}
    return survey


def run_index(cfg: dict[str, Any], run_id: str) -> int:
    return list(cfg["runs"]).index(run_id)


def stage_params(cfg: dict[str, Any], stage: str, run_id: str | None) -> Any:
    """The JSON-able parameters of ``stage`` for ``run_id`` (what the Snakefile's rules pass)."""
    if stage == "condition":
        return {"condition": cfg["condition"], "wheel_radius_m": cfg["ingest"]["wheel_radius_m"]}
    if stage == "report-sweep":
        return {
            "campaign": cfg["campaign"],
            "navigate": cfg["navigate"],
            "simulation": cfg["simulation"],
            "tyre_lambda": _tyre_lambda(cfg),
        }
    if stage == "error-analysis":
        return cfg["error_analysis"]
    if stage == "model-tracking":
        return {}
    if stage == "lambda-study":
        return {
            "runs": cfg["runs"],
            "survey": cfg["survey"],
            "simulation": cfg["simulation"],
            "condition": cfg["condition"],
            "wheel_radius_m": cfg["ingest"]["wheel_radius_m"],
            "navigate": cfg["navigate"],
            "lambda_study": cfg["lambda_study"],
        }
    if stage == "lambda-table":
        return {"runs": cfg["runs"], "survey": cfg["survey"], "navigate": cfg["navigate"]}
    if stage == "report-montage":
        return {
            "runs": cfg["runs"],
            "survey": cfg["survey"],
            "run_surveys": {r: run_survey(cfg, r) for r in cfg["runs"]},
        }
    if stage == "report-campaign":
        return {
            "campaign": cfg["campaign"],
            "survey": cfg["survey"],
            "navigate": cfg["navigate"],
            "runs": cfg["runs"],
            "sweep": cfg["sweep"],
            "tyre_lambda": _tyre_lambda(cfg),
        }
    if run_id is None or run_id not in cfg["runs"]:
        raise ValueError(f"stage {stage}: give --run, one of {sorted(cfg['runs'])}")
    run = cfg["runs"][run_id]
    base = {
        "run_id": run_id,
        "run": run,
        "survey": run_survey(cfg, run_id),
        "navigate": cfg["navigate"],
    }
    if stage == "ingest":
        from pipeline.workflow import companion_log, run_format

        run = {**run, "format": run_format(run)}
        if run["format"] == "crossbow":
            run["companion_log"] = companion_log(cfg, run_id)
        return {"ingest": cfg["ingest"], "run": run}
    if stage in ("simulate", "simulate-crossbow"):
        return {
            **base,
            "simulation": cfg["simulation"],
            "topics": cfg["ingest"]["topics"],
            "t0_ns": cfg["simulation"]["epoch_ns"] + run_index(cfg, run_id) * 3_600_000_000_000,
        }
    if stage in ("report-signals", "report-algorithms"):
        return {**base, "wheel_radius_m": cfg["ingest"]["wheel_radius_m"]}
    if stage == "score":
        return {**base, "score": cfg["score"]}
    if stage in ("export-gis", "export-foxglove"):
        return {**base, "ingest": {"gnss_origin": cfg["ingest"].get("gnss_origin")}}
    if stage == "sweep":
        return {
            **base,
            "sweep": cfg["sweep"],
            "condition": cfg["condition"],
            "wheel_radius_m": cfg["ingest"]["wheel_radius_m"],
            "score": cfg["score"],
        }
    return base


def _tyre_lambda(cfg: dict[str, Any]) -> float | None:
    from pipeline.campaign import tyre_lambda

    if not any("simulate" in r for r in cfg["runs"].values()):
        return None
    return tyre_lambda(cfg["simulation"])
