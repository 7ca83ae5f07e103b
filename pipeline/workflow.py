"""Helpers the Snakefile uses: config checks at start-up and per-rule parameter strings.

Kept here (importable, testable) so the Snakefile holds only rules.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pipeline.config import stage_params

SIMULATED_DIR = "raw/simulated"


def run_format(run: dict[str, Any]) -> str:
    """``mcap`` or ``crossbow``: a simulated run's ``simulate.format``, else the run's ``format``."""
    if "simulate" in run:
        return run["simulate"].get("format", "mcap")
    return run.get("format", "mcap")


def _under_simulated_dir(path: str) -> bool:
    """Whether ``path`` (relative to the working directory, or absolute) lies in raw/simulated/,
    by name or once links are followed."""
    if os.path.normpath(path).startswith(SIMULATED_DIR + os.sep):
        return True
    try:
        Path(path).resolve().relative_to(Path(SIMULATED_DIR).resolve())
    except ValueError:
        return False
    return True


def sim_run_pattern(config: dict[str, Any], fmt: str) -> str:
    """The ``run`` wildcard regex of a simulate rule: exactly the ids of the runs it simulates.

    Without it the rule claims any ``raw/simulated/<id>.<ext>``; constrained, no other file can
    be planned (or deleted by ``--forceall``) as its output. ``(?!)`` matches nothing.
    """
    ids = [r for r, run in config["runs"].items() if "simulate" in run and run_format(run) == fmt]
    return "|".join(re.escape(r) for r in ids) or "(?!)"


def check_runs(config: dict[str, Any]) -> None:
    """Fail before any job runs when a run names no input, two inputs, or a missing file, or
    keeps a real log in the simulator's output folder."""
    for run_id, run in config["runs"].items():
        key = f"config key runs.{run_id}"
        has_input, has_sim = "input" in run, "simulate" in run
        if has_input == has_sim:
            raise ValueError(f"{key}: give exactly one of 'input' (a log file) or 'simulate'")
        for k in ("input", "companion_log"):
            # raw/simulated/ belongs to the simulate rules: --forceall, a clean-up, or a
            # simulated run of the same name there would delete or overwrite a real log.
            if has_input and k in run and _under_simulated_dir(run[k]):
                raise ValueError(
                    f"{key}.{k}: {run[k]} lies in {SIMULATED_DIR}/, the simulator's output "
                    "folder (its files may be deleted and regenerated); move the real log "
                    "elsewhere, e.g. raw/"
                )
        if has_input and not Path(run["input"]).is_file():
            raise FileNotFoundError(f"{key}.input: file not found: {run['input']}")
        if has_input and run_format(run) == "crossbow":
            if "companion_log" not in run:
                raise ValueError(
                    f"{key}.companion_log: a Crossbow capture needs its speed / wheel-tick log"
                )
            if not Path(run["companion_log"]).is_file():
                raise FileNotFoundError(
                    f"{key}.companion_log: file not found: {run['companion_log']}"
                )
        if has_sim and "along_m" not in (run.get("start") or {}):
            raise ValueError(f"{key}.start.along_m: needed to place a simulated run")
        if config["navigate"]["initial_pose"] in ("survey", "se2") and not run.get("start"):
            raise ValueError(f"{key}.start: needed by navigate.initial_pose = survey")
    needs_ticks = (
        "refined" in config["navigate"]["algorithms"]
        or config["condition"]["speed_source"] == "ticks"
    )
    all_crossbow = all(run_format(r) == "crossbow" for r in config["runs"].values())
    if needs_ticks and not config["ingest"]["topics"]["wheel_ticks"] and not all_crossbow:
        raise ValueError(
            "config key ingest.topics.wheel_ticks: navigate.algorithms includes refined (or "
            "condition.speed_source is ticks), which needs a wheel-tick topic"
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
    if "input" in run:
        return run["input"]
    ext = "xbow" if run_format(run) == "crossbow" else "mcap"
    return f"{SIMULATED_DIR}/{run_id}.{ext}"


def companion_log(config: dict[str, Any], run_id: str) -> str:
    """The companion speed / wheel-tick log of a Crossbow run."""
    run = config["runs"][run_id]
    return f"{SIMULATED_DIR}/{run_id}.companion.csv" if "simulate" in run else run["companion_log"]


def run_inputs(config: dict[str, Any]) -> Callable[[Any], dict[str, str]]:
    """Input function of the ingest rule: the raw log, plus the companion log of a capture."""

    def f(wildcards: Any) -> dict[str, str]:
        run = config["runs"][wildcards.run]
        files = {"log": run_input(config, wildcards.run)}
        if run_format(run) == "crossbow":
            files["companion"] = companion_log(config, wildcards.run)
        return files

    return f


def params_json(config: dict[str, Any], stage: str) -> Callable[[Any], str]:
    """A params function for ``stage``: the JSON the CLI's ``--params`` takes, for the job's run."""

    def f(wildcards: Any) -> str:
        return json.dumps(
            stage_params(config, stage, getattr(wildcards, "run", None)), sort_keys=True
        )

    return f
