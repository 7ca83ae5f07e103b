"""Helpers the Snakefile uses: config checks at start-up and per-rule parameter strings.

Kept here (importable, testable) so the Snakefile holds only rules.
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pipeline import paths as P
from pipeline.config import stage_params
from pipeline.errors import ConfigError
from pipeline.runs import SIMULATED_DIR, run_format, run_inputs, run_survey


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


#: Run ids: they name folders and files. Matched with fullmatch: the schema's ``^...$`` pattern
#: lets ``"a\n"`` through (``$`` matches before a trailing newline; JSON Schema has no ``\Z``).
RUN_ID = re.compile(r"[A-Za-z0-9_-]+")


def _key(path: Any) -> str:
    """``survey.origin_en_m[0]``: dict keys joined by dots, list indices in brackets."""
    out = ""
    for p in path:
        if isinstance(p, int) or str(p).startswith("["):
            out += p if isinstance(p, str) else f"[{p}]"
        else:
            out += f".{p}" if out else str(p)
    return out or "(top level)"


def validate_config(config: dict[str, Any], schema_path: str | Path) -> None:
    """snakemake.utils.validate (which fills the schema's defaults), with its error shortened.

    Why: on failure snakemake's validate prints the whole failing sub-schema — for an unknown
    key in a run, 1295 lines. Here each error is one line: the config key and jsonschema's
    message (e.g. "Additional properties are not allowed ('bogus' was unexpected)").
    """
    import yaml
    from snakemake.utils import validate

    coerce_to_schema(config, yaml.safe_load(Path(schema_path).read_text()))
    try:
        validate(config, str(schema_path))
    except Exception:  # snakemake's WorkflowError; its text is the dump
        import jsonschema

        schema = yaml.safe_load(Path(schema_path).read_text())
        cls = jsonschema.validators.validator_for(schema)
        errors = sorted(cls(schema).iter_errors(config), key=lambda e: list(map(str, e.path)))
        if not errors:
            raise
        lines = [f"config key {_key(e.absolute_path)}: {e.message}" for e in errors[:10]]
        if len(errors) > 10:
            lines.append(f"... and {len(errors) - 10} more")
        raise ConfigError(
            f"invalid config (schema {schema_path}):\n  " + "\n  ".join(lines)
        ) from None


def coerce_to_schema(
    config: Any, schema: dict[str, Any], node: dict[str, Any] | None = None
) -> Any:
    """Numbers and booleans given as strings where the schema wants numbers, in place.

    Why: Snakemake parses ``--config key=VALUE`` with YAML's BaseLoader when VALUE is a mapping,
    which keeps every scalar a string: ``--config sweep='{lambda: {start: 1.0}}'`` arrives as
    ``{'lambda': {'start': '1.0'}}`` and fails the schema ("'1.0' is not of type 'number'").
    A config file never has a quoted number where the schema wants one, so this changes nothing
    for files.
    """
    node = schema if node is None else node
    if "$ref" in node:
        target = schema
        for part in node["$ref"].lstrip("#/").split("/"):
            target = target[part]
        node = {**target, **{k: v for k, v in node.items() if k != "$ref"}}
    for alt in node.get("anyOf", []):
        config = coerce_to_schema(config, schema, alt)
    types = node.get("type", [])
    types = [types] if isinstance(types, str) else types
    if isinstance(config, str):
        if "integer" in types and re.fullmatch(r"[-+]?\d+", config):
            return int(config)
        if "number" in types:
            try:
                return float(config)
            except ValueError:
                return config
        if "boolean" in types and config.lower() in ("true", "false"):
            return config.lower() == "true"
        if "null" in types and config in ("null", "~", ""):
            return None
        return config
    if isinstance(config, dict):
        props = node.get("properties", {})
        extra = node.get("additionalProperties")
        for k in list(config):
            sub = props.get(k, extra if isinstance(extra, dict) else None)
            if sub is not None:
                config[k] = coerce_to_schema(config[k], schema, sub)
    elif isinstance(config, list) and isinstance(node.get("items"), dict):
        for i, v in enumerate(config):
            config[i] = coerce_to_schema(v, schema, node["items"])
    return config


def check_finite(config: Any, path: tuple[str, ...] = ()) -> None:
    """Refuse NaN and ±inf anywhere in the config (YAML ``.nan``, ``.inf``), naming the key.

    JSON Schema's ``minimum`` / ``exclusiveMinimum`` do not catch them: NaN compares false with
    every bound, so ``minimum: 0`` lets it through, and ``.inf`` passes any lower bound; either
    would then run every job and poison the results.
    """
    if isinstance(config, float) and not math.isfinite(config):
        raise ConfigError(f"config key {_key(path)}: {config} is not a finite number")
    if isinstance(config, dict):
        for k, v in config.items():
            check_finite(v, (*path, str(k)))
    elif isinstance(config, list):
        for i, v in enumerate(config):
            check_finite(v, (*path, f"[{i}]"))


def check_surveys(config: dict[str, Any]) -> None:
    """Open and parse every survey file the config names (the campaign's and each run's) before
    any job runs, so a missing or garbled file stops the campaign naming the key and the file,
    not a navigate job half-way through."""
    from pipeline.campaign import survey_from_config

    places = {
        f"runs.{r}.survey" if run.get("survey") else "survey": run_survey(config, r)
        for r, run in config["runs"].items()
    }
    for key, survey in places.items():
        if not survey or survey.get("type") != "file":
            continue
        path = survey.get("path")
        if not path:
            raise ConfigError(f"config key {key}.path: needed when {key}.type is file")
        if not Path(path).is_file():
            raise ConfigError(f"config key {key}.path: file not found: {path}")
        try:
            survey_from_config(survey)
        except (ValueError, UnicodeDecodeError, OSError) as e:
            raise ConfigError(f"config key {key}.path: {path}: {e}") from None


def check_runs(config: dict[str, Any]) -> None:
    """Fail before any job runs when a run names no input, two inputs, or a missing file, or
    keeps a real log in the simulator's output folder; or when a float is not finite or a run
    id is not letters, digits, - and _ only."""
    check_finite(config)
    check_surveys(config)
    for run_id, run in config["runs"].items():
        if not isinstance(run_id, str) or not RUN_ID.fullmatch(run_id):
            raise ConfigError(
                f"config key runs.{run_id!r}: a run id must be letters, digits, - and _ only"
            )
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
        if has_input:
            _probe_inputs(config, run_id, run)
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


def _probe_inputs(config: dict[str, Any], run_id: str, run: dict[str, Any]) -> None:
    """Open and parse the head of a real run's log (and companion log) at start-up
    (:mod:`pipeline.input_checks`)."""
    from pipeline import input_checks

    key = f"runs.{run_id}"
    if run_format(run) == "crossbow":
        input_checks.check_crossbow_input(
            f"{key}.input", run["input"], config["ingest"]["crossbow"]
        )
        input_checks.check_companion_input(
            f"{key}.companion_log", run["companion_log"], run.get("companion_csv")
        )
        return
    topics = {**config["ingest"]["topics"], **(run.get("topics") or {})}
    topics_key = f"{key}.topics" if run.get("topics") else "ingest.topics"
    from_ref = bool(run.get("speed_from_reference", config["ingest"].get("speed_from_reference")))
    input_checks.check_mcap_input(f"{key}.input", run["input"], topics, topics_key, from_ref)


def simulation_sections(config: dict[str, Any]) -> bool:
    """Whether the simulation-only jobs and report sections run (``report.simulation_sections``:
    ``auto`` = when the campaign has a simulated run)."""
    want = config.get("report", {}).get("simulation_sections", "auto")
    if want == "auto":
        return any("simulate" in r for r in config["runs"].values())
    return want == "on"


def lambda_study_cases(config: dict[str, Any]) -> list[str]:
    """The λ study's case jobs (rule lambda_study_case; none without a simulation section, or
    without a simulated block run with a survey: :func:`pipeline.stages.lambda_study.case_jobs`)."""
    if not simulation_sections(config):
        return []
    from pipeline.stages.lambda_study import case_jobs

    return list(case_jobs(stage_params(config, "lambda-study", None)))


def path_variants(config: dict[str, Any]) -> list[str]:
    """Names of the path variants every run gets (see :mod:`pipeline.stages.navigate`)."""
    from pipeline.stages.navigate import variants

    return variants(config["navigate"])


def variant_args(flag: str, paths: Any, names: list[str]) -> str:
    """``--flag name=path`` for every variant (the CLI's ALGO=PATH pairs)."""
    return " ".join(f"{flag} {n}={p}" for n, p in zip(names, paths, strict=True))


def ingest_inputs(config: dict[str, Any]) -> Callable[[Any], dict[str, str]]:
    """Input function of the ingest rule: :func:`pipeline.runs.run_inputs` of the job's run."""

    def f(wildcards: Any) -> dict[str, str]:
        return run_inputs(config, wildcards.run)

    return f


def calibration_runs(config: dict[str, Any], run_id: str) -> list[str]:
    """The runs whose tables ``run_id``'s calibration reads: itself first, then (for split
    other_runs) its vehicle's other runs."""
    cal = config.get("calibration") or {}
    runs = config["runs"]
    vehicle = runs[run_id].get("vehicle")
    if cal.get("split") != "other_runs" or vehicle is None:
        return [run_id]
    return [run_id] + [r for r in runs if r != run_id and runs[r].get("vehicle") == vehicle]


def calibration_inputs(config: dict[str, Any]) -> Callable[[Any], dict[str, list[str]]]:
    """Input function of the calibrate rule: the signals and reference of each run it reads."""

    def f(wildcards: Any) -> dict[str, list[str]]:
        rr = calibration_runs(config, wildcards.run)
        return {
            "signals": [P.SIGNALS.format(run=r) for r in rr],
            "reference": [P.REFERENCE.format(run=r) for r in rr],
        }

    return f


def calibration_args(run_ids: list[str], signals: Any, reference: Any) -> str:
    """The calibrate command's ``--run-tables RUN:SIGNALS:REFERENCE`` options."""
    return " ".join(
        f"--run-tables {r}:{s}:{t}" for r, s, t in zip(run_ids, signals, reference, strict=True)
    )


def calibrated(config: dict[str, Any]) -> dict[str, str]:
    """``{"calibration": <the run's calibration.json>}`` for the rules that apply it, when
    ``calibration.fit`` asks for a fit; else nothing (the rule calibrate is not in the DAG)."""
    return {"calibration": P.CALIBRATION} if (config.get("calibration") or {}).get("fit") else {}


def optional_arg(flag: str, inputs: Any, key: str) -> str:
    """``FLAG PATH`` when the rule's input ``key`` exists, else nothing."""
    return f"{flag} {inputs[key]}" if key in inputs.keys() else ""


def params_json(config: dict[str, Any], stage: str) -> Callable[[Any], str]:
    """A params function for ``stage``: the JSON the CLI's ``--params`` takes, for the job's run."""

    def f(wildcards: Any) -> str:
        return json.dumps(
            stage_params(config, stage, getattr(wildcards, "run", None)), sort_keys=True
        )

    return f


# --------------------------------------------------------------------------------------------
# Memory a job declares (resources: mem_mb), from the size of its run
# --------------------------------------------------------------------------------------------
#: Per rule: (floor MB, base MB, MB per million IMU samples, MB per million 1 kHz truth samples).
#: Fits of peak RSS (Snakemake's benchmark ``max_rss``) against each run's IMU samples, measured
#: with ``benchmarks/bench_campaign_scale.py`` (the default campaign, 6 runs of 2.8 min; 24 runs
#: of 2.5 min; 6 runs of 9.5 min; at 100 Hz: 0.015-0.058 M samples per run, 36 runs). Two come
#: from the measurement of #19 (a 20-minute run at 500 Hz, 0.6 M IMU and 1.2 M truth samples:
#: simulate 1.9 GB, navigate 0.6, sweep 0.7, ingest 0.15): the simulator's split between the
#: truth it builds at 1 kHz whatever the IMU rate and its IMU messages, and the sweep's slope,
#: which the short runs leave within their noise (299 MB per M measured, 650 from #19). ``simulate_crossbow`` is taken as ``simulate``
#: and ``archive`` (streamed) as flat; neither was measured. The floor is what every rule
#: declared before the estimate, so a campaign of the default's size declares what it did.
#: Campaign-level rules sum the samples of the runs they read; the simulation-only ones (model
#: tracking, error analysis) do not read runs and declare their floor. The slopes of export_gis,
#: export_foxglove, report_signals and report_algorithms were re-measured after they stopped
#: holding every full-rate table at once (one 20.5-minute run at 1 kHz, 1.23 M samples: 635, 858,
#: 638 and 885 MB peak RSS, was 1331, ≈9700 (modelled), 1264 and 1911), rounded up. navigate
#: was re-measured after it stopped holding whole-record temporaries (every variant of one 1 kHz
#: run cut or repeated to 0.15, 0.31, 1.23 and 3.68 M samples: 336, 351, 452 and 784 MB peak
#: RSS, was 435, 586, 1308 and 2968); the least-squares line, rounded up.
MEM_MODEL: dict[str, tuple[int, float, float, float]] = {
    "simulate": (1500, 300.0, 250.0, 160.0),
    "simulate_crossbow": (1500, 300.0, 250.0, 160.0),
    "ingest": (2000, 121.0, 290.0, 0.0),
    "condition": (1500, 200.0, 370.0, 0.0),
    "navigate": (1500, 310.0, 130.0, 0.0),
    "score": (1000, 284.0, 500.0, 0.0),
    "export_gis": (1000, 190.0, 460.0, 0.0),
    "export_foxglove": (1000, 218.0, 210.0, 0.0),
    "sweep_run": (2500, 321.0, 310.0, 0.0),
    "sweep_campaign": (1000, 245.0, 30.0, 0.0),
    "report_run": (1000, 226.0, 515.0, 0.0),
    "report_signals": (1000, 298.0, 320.0, 0.0),
    "report_algorithms": (1000, 274.0, 80.0, 0.0),
    "model_tracking": (1500, 227.0, 0.0, 0.0),
    "error_analysis": (1000, 245.0, 0.0, 0.0),
    "lambda_table": (2000, 285.0, 230.0, 0.0),
    # in memory, one run of at most lambda_study.max_laps laps at a time: the default
    # campaign's 30 cases peaked at 390-417 MB (Snakemake's sampled max_rss), under the floor
    "lambda_study_case": (1500, 0.0, 0.0, 0.0),
    # the gather reads the cases' small tables
    "lambda_study": (1000, 0.0, 0.0, 0.0),
    # Issue #27's rules, estimated, not yet measured: calibrate holds five float columns of
    # each run it reads (its vehicle's, stacked); outages one full path at a time (five
    # columns) beside the signals' and the IMU's columns it reads (~600 B per IMU sample);
    # report_outages the outage tables (a few hundred rows per run).
    "calibrate": (1000, 250.0, 300.0, 0.0),
    "outages": (1500, 300.0, 600.0, 0.0),
    "report_outages": (1000, 231.0, 0.0, 0.0),
    "report_montage": (1000, 231.0, 170.0, 0.0),
    "report_campaign": (1000, 139.0, 50.0, 0.0),
    "archive": (1000, 0.0, 0.0, 0.0),
}

# Refits of MEM_MODEL for long logs (#19 item 5), each on a 5.1-minute 1 kHz run (0.307 M IMU
# samples) and its first half. report_algorithms, after it read one table at a time, batch-wise,
# only the columns it draws: 280 and 277 MB (were 483 and 370, 734 MB per M); the slope declared
# is what one table's drawn columns and their derived series hold at once (~65 B per sample),
# above the 20 MB per M measured.
# export_foxglove, after it read only the columns it writes, batch-wise, decimated before
# converting, and its messages kept columns as arrays (not lists): 260 and 239 MB (were 405 and
# 295, 715 MB per M; 138 now). sweep_run, after it read its tables batch-wise (the IMU again per
# cutoff, dropped once conditioned) and freed each λ's and variant's path before the next: 537
# and 426 MB (were 598 and 448, 979 MB per M; 727 now; numba's kernels cached, a first run
# compiles them for ~35 MB more). Most of what is left is the Complete Algorithm's RK4 on (n, 3)
# lists (navigate's code): merged with its block-wise RK4 (branch navmem) the same runs take 416
# and 369 MB, a fit of (321, 310) once both are in.

#: A rule not measured yet (a new stage) declares the smallest floor until it is fitted.
DEFAULT_MEM_MODEL: tuple[int, float, float, float] = (1000, 0.0, 0.0, 0.0)
#: Headroom over the fitted peak: RSS varies with the data (rest, stops, damage), and the fits
#: are extrapolated from runs of at most 10 min.
MEM_MARGIN = 1.5
#: Compressed MCAP bytes per IMU sample in the simulator's logs (IMU, odometry at the IMU rate,
#: speed, wheel ticks; ~220 B): a logged run's samples are estimated from its file sizes. A log
#: with fewer streams per IMU sample is over-estimated, on the safe side.
LOG_BYTES_PER_IMU_SAMPLE = 200.0
#: Simulated time per lap beyond distance / cruise speed: braking into and leaving corners
#: (fitted to the default runs), and the truth rate of :mod:`pipeline.stages.simulate`.
_CORNER_FACTOR = 1.15
_TRUTH_RATE_HZ = 1000.0


def simulated_duration_s(config: dict[str, Any], run_id: str) -> float:
    """About how long a simulated run lasts [s]: its route over its cruise speed, with rests."""
    from pipeline.campaign import survey_from_config

    spec = config["runs"][run_id]["simulate"]
    sim = config.get("simulation", {})
    kind = spec.get("route", "block")
    if kind == "block":
        survey = survey_from_config(run_survey(config, run_id))
        lap_m = survey.perimeter_m if survey is not None else 600.0
    elif kind == "figure_eight":
        lap_m = 4 * math.pi * spec.get("radius_m", 20.0)
    else:
        lap_m = spec.get("wavelength_m", 60.0)
    move_s = _CORNER_FACTOR * spec["laps"] * lap_m / spec["cruise_speed_mps"]
    rest_s = spec.get("rest_start_s", 15.0) + spec.get("rest_end_s", 15.0)
    stops_s = len(sim.get("stops", [])) * sim.get("stop_s", 5.0)
    return move_s + rest_s + stops_s


def run_samples(config: dict[str, Any], run_id: str) -> tuple[float, float]:
    """(IMU samples, 1 kHz truth samples) of a run, in millions: from the simulated duration and
    ``simulation.imu_rate_hz``, or from the size of a logged run's files."""
    run = config["runs"][run_id]
    if "simulate" in run:
        d = simulated_duration_s(config, run_id)
        rate = config.get("simulation", {}).get("imu_rate_hz", 100.0)
        return d * rate / 1e6, d * _TRUTH_RATE_HZ / 1e6
    size = sum(Path(run[k]).stat().st_size for k in ("input", "companion_log") if run.get(k))
    return size / LOG_BYTES_PER_IMU_SAMPLE / 1e6, 0.0


#: ``resources: runtime`` [min] of a rule (a cluster's time limit): the default, and the rules
#: that need longer.
DEFAULT_RUNTIME_MIN = 5
RUNTIME_MIN: dict[str, int] = {
    "ingest": 10,
    "condition": 10,
    "navigate": 10,
    "sweep_run": 15,
    "model_tracking": 10,
    "lambda_table": 10,
    "lambda_study_case": 10,
    "archive": 10,
}


def resources(config: dict[str, Any], rule: str) -> dict[str, Any]:
    """A rule's ``resources``: ``mem_mb`` from :func:`mem_mb`, ``runtime`` from
    :data:`RUNTIME_MIN` (else :data:`DEFAULT_RUNTIME_MIN`). Threads stay Snakemake's default, 1:
    every stage runs on one core."""
    return {"mem_mb": mem_mb(config, rule), "runtime": RUNTIME_MIN.get(rule, DEFAULT_RUNTIME_MIN)}


# simulate, after its MCAP writer encoded a block of messages at a time, its vibration was
# generated in blocks and the whole-run rotation matrices went (one 1 kHz run: 0.307 M and 3.6 M
# IMU = truth samples, 437 and 1780 MB peak RSS, were 1000 and ~9900 modelled; the default
# campaign's 100 Hz runs ≤ 321 MB): 160 B per truth sample (the truth the IMU and the odometry
# are built from) and 250 per IMU sample. sweep_run refitted merged with navigate's block-wise
# RK4: 321 MB + 310 MB per M.
# The 1-hour 1 kHz check (one 55-minute run, 3.32 M IMU samples; each job's kernel high-water
# mark, motonav under MOTONAV_PEAK_RSS): export_gis 1703 MB, score 1658, condition 1426,
# sweep_run 1318, report_signals 1253 (1347 sampled by Snakemake, the job's process tree),
# report_run 1202, ingest 1071, export_foxglove 893, navigate 742, report_algorithms 526;
# simulate 1780 at 3.6 M. The slopes of ingest, condition, export_gis, export_foxglove,
# report_signals and report_algorithms were raised to these (rounded up), the others cover them.


def mem_mb(config: dict[str, Any], rule: str) -> Callable[[Any], int]:
    """``resources: mem_mb`` of ``rule``: a function of the job's run (or of all runs, for a
    campaign-level rule), from :data:`MEM_MODEL` (:data:`DEFAULT_MEM_MODEL` for a rule not in
    it), never below the rule's floor."""
    floor, base, per_imu, per_truth = MEM_MODEL.get(rule, DEFAULT_MEM_MODEL)
    simulation_only = rule in (
        "model_tracking",
        "error_analysis",
        "lambda_study_case",
        "lambda_study",
    )

    def f(wildcards: Any) -> int:
        run = getattr(wildcards, "run", None)
        if simulation_only:
            return floor
        runs = [run] if run is not None else list(config["runs"])
        imu = truth = 0.0
        for r in runs:
            i, t = run_samples(config, r)
            imu, truth = imu + i, truth + t
        est = MEM_MARGIN * (base + per_imu * imu + per_truth * truth)
        return max(floor, math.ceil(est / 100.0) * 100)

    return f
