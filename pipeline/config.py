"""Campaign config outside Snakemake: load, validate against ``config/schema.yaml``, select the
parameters each stage needs (the same selection the Snakefile makes, from the stage registry)."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml


def schema_path() -> Path:
    """The campaign schema of this code: ``config/schema.yaml`` of the checkout the package is
    in (the file the Snakefile validates with), wherever the config being read lives."""
    return Path(__file__).resolve().parent.parent / "config" / "schema.yaml"


def default_schema_path(config_path: str | Path) -> Path:
    """The schema a config is validated with when none is given: the package's
    (:func:`schema_path`), not a file beside the config, so a config elsewhere keeps its schema."""
    return schema_path()


def load_config(path: str | Path, schema: str | Path | None = None) -> dict[str, Any]:
    """Read and validate a config, filling the schema's defaults (as snakemake.utils.validate)."""
    from snakemake.utils import validate

    cfg = yaml.safe_load(Path(path).read_text())
    validate(cfg, str(schema or default_schema_path(path)))
    return copy.deepcopy(cfg)


def stage_params(cfg: dict[str, Any], stage: str, run_id: str | None) -> Any:
    """The JSON-able parameters of ``stage`` for ``run_id`` (what the Snakefile's rules pass),
    as the stage declares them (:mod:`pipeline.stages.registry`)."""
    from pipeline.stages.registry import stage_params as declared

    return declared(cfg, stage, run_id)
