"""Facts about a campaign's runs, read from the validated config: where each run's raw inputs
are, which format they are in, which survey it is scored on.

One module so the Snakefile's helpers (:mod:`pipeline.workflow`), the stage parameters
(:mod:`pipeline.config`) and the archive (:mod:`pipeline.archive`) agree on every path without
importing each other. Pure functions of the config dict; nothing here touches Snakemake.
"""

from __future__ import annotations

from typing import Any

#: The simulator's output folder: only the simulate rules write here.
SIMULATED_DIR = "raw/simulated"


def run_ids(config: dict[str, Any]) -> list[str]:
    """The campaign's run ids, in config order."""
    return list(config["runs"])


def run_index(config: dict[str, Any], run_id: str) -> int:
    """Position of ``run_id`` in the config (it sets a simulated run's clock epoch)."""
    return run_ids(config).index(run_id)


def run_format(run: dict[str, Any]) -> str:
    """``mcap`` or ``crossbow``: a simulated run's ``simulate.format``, else the run's ``format``."""
    if "simulate" in run:
        return run["simulate"].get("format", "mcap")
    return run.get("format", "mcap")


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


def run_inputs(config: dict[str, Any], run_id: str) -> dict[str, str]:
    """Every raw file a run's ingest reads, by role: ``log``, plus ``companion`` for a capture."""
    files = {"log": run_input(config, run_id)}
    if run_format(config["runs"][run_id]) == "crossbow":
        files["companion"] = companion_log(config, run_id)
    return files


def run_survey(config: dict[str, Any], run_id: str) -> dict[str, Any]:
    """The survey a run is scored on: its own ``runs.<run>.survey``, else the campaign's."""
    survey = config["runs"][run_id].get("survey") or config["survey"]
    if survey.get("crs") == "wgs84" and not survey.get("gnss_origin"):
        # A WGS-84 survey lives in the GNSS reference's frame: the same origin.
        survey = {**survey, "gnss_origin": config["ingest"]["gnss_origin"]}
    return survey
