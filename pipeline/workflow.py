"""Helpers the Snakefile uses: config checks at start-up and per-rule parameter strings.

Kept here (importable, testable) so the Snakefile holds only rules.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pipeline.config import stage_params

SIMULATED_DIR = "raw/simulated"


def check_runs(config: dict[str, Any]) -> None:
    """Fail before any job runs when a run names no input, two inputs, or a missing file."""
    for run_id, run in config["runs"].items():
        has_input, has_sim = "input" in run, "simulate" in run
        if has_input == has_sim:
            raise ValueError(
                f"config key runs.{run_id}: give exactly one of 'input' (a log file) or 'simulate'"
            )
        if has_input and not Path(run["input"]).is_file():
            raise FileNotFoundError(
                f"config key runs.{run_id}.input: file not found: {run['input']}"
            )
        if has_sim and "along_m" not in (run.get("start") or {}):
            raise ValueError(
                f"config key runs.{run_id}.start.along_m: needed to place a simulated run"
            )
        if config["navigate"]["initial_pose"] == "survey" and not run.get("start"):
            raise ValueError(
                f"config key runs.{run_id}.start: needed by navigate.initial_pose = survey"
            )


def path_variants(config: dict[str, Any]) -> list[str]:
    """Names of the path variants every run gets (see :mod:`pipeline.stages.navigate`)."""
    from pipeline.stages.navigate import variants

    return variants(config["navigate"])


def variant_args(flag: str, paths: Any, names: list[str]) -> str:
    """``--flag name=path`` for every variant (the CLI's ALGO=PATH pairs)."""
    return " ".join(f"{flag} {n}={p}" for n, p in zip(names, paths, strict=True))


def run_input(config: dict[str, Any], run_id: str) -> str:
    """The raw log of a run: the configured file, or the simulator's output."""
    run = config["runs"][run_id]
    return run["input"] if "input" in run else f"{SIMULATED_DIR}/{run_id}.mcap"


def run_inputs(config: dict[str, Any]) -> Callable[[Any], dict[str, str]]:
    """Input function of the ingest rule: the raw log, plus the companion log of a capture."""

    def f(wildcards: Any) -> dict[str, str]:
        run = config["runs"][wildcards.run]
        files = {"log": run_input(config, wildcards.run)}
        if run.get("format") == "crossbow":
            files["companion"] = run["companion_log"]
        return files

    return f


def params_json(config: dict[str, Any], stage: str) -> Callable[[Any], str]:
    """A params function for ``stage``: the JSON the CLI's ``--params`` takes, for the job's run."""

    def f(wildcards: Any) -> str:
        return json.dumps(
            stage_params(config, stage, getattr(wildcards, "run", None)), sort_keys=True
        )

    return f
