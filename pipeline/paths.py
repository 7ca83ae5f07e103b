"""Where each workflow output lives: every path pattern named once, used by the Snakefile for a
rule's outputs and for the inputs of the rules that read them.

Patterns keep Snakemake's ``{run}`` wildcard; :func:`variant_paths` fills the path variants.
"""

from __future__ import annotations

RESULTS = "results"
REPORTS = "reports"

#: One run's folder: ingest writes its canonical tables here.
RUN_DIR = "results/{run}"
IMU = f"{RUN_DIR}/imu.parquet"
SPEED = f"{RUN_DIR}/speed.parquet"
REFERENCE = f"{RUN_DIR}/reference.parquet"
WHEEL_TICKS = f"{RUN_DIR}/wheel_ticks.parquet"
QA = f"{RUN_DIR}/qa.json"
SIGNALS = f"{RUN_DIR}/signals.parquet"
CONDITION = f"{RUN_DIR}/condition.json"
PATH = f"{RUN_DIR}/path_{{variant}}.parquet"
METRICS = f"{RUN_DIR}/metrics.json"
GIS = f"{RUN_DIR}/paths.{{ext}}"
FOXGLOVE = f"{RUN_DIR}/navigation.mcap"
RUN_SWEEP = f"{RUN_DIR}/sweep_lambda.parquet"
#: The run's calibration from its reference (rule calibrate, when calibration.fit is not empty).
CALIBRATION = f"{RUN_DIR}/calibration.json"
#: The run's GNSS-outage score (rule outages).
OUTAGES = f"{RUN_DIR}/outages.parquet"

SWEEP_TABLE = "results/sweep_lambda.parquet"
METRICS_TABLE = "results/metrics.csv"
MODEL_TRACKING = "results/model_tracking.json"
ERROR_ANALYSIS = "results/error_analysis.json"
LAMBDA_TABLE = "results/lambda_table.json"
LAMBDA_STUDY = "results/lambda_study.json"
#: One case of the λ study (rule lambda_study_case): every run's objective over the λ grid.
LAMBDA_STUDY_CASE = "results/lambda_study/{case}.json"

RUN_PATHS_FIGURE = "reports/{run}/paths.png"
SIGNALS_FIGURE = "reports/{run}/signals.png"
ALGORITHMS_FIGURE = "reports/{run}/algorithms.png"
SWEEP_FIGURE = "reports/sweep_lambda.png"
MODEL_TRACKING_FIGURE = "reports/model_tracking.png"
ERROR_FIGURE = "reports/error_growth.png"
LAMBDA_FIGURE = "reports/lambda_table.png"
LAMBDA_STUDY_FIGURE = "reports/lambda_study.png"
MONTAGE = "reports/campaign_paths.png"
OUTAGES_FIGURE = "reports/outages.png"
INDEX = "reports/index.html"
ARCHIVE = "reports/campaign.tar.gz"


def variant_paths(variants: list[str], run: str = "{run}") -> list[str]:
    """The path table of each variant, for one run (default: the ``{run}`` wildcard)."""
    return [PATH.format(run=run, variant=v) for v in variants]


def log(rule: str, per_run: bool = True, wildcard: str = "run") -> str:
    """A rule's log file (its command's stderr): one per ``{wildcard}`` unless not ``per_run``."""
    return f"results/logs/{rule}/{{{wildcard}}}.log" if per_run else f"results/logs/{rule}.log"


def benchmark(rule: str, per_run: bool = True, wildcard: str = "run") -> str:
    """A rule's Snakemake benchmark file (wall time, peak memory)."""
    if not per_run:
        return f"results/benchmarks/{rule}.tsv"
    return f"results/benchmarks/{rule}/{{{wildcard}}}.tsv"
