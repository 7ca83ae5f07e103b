"""The stage registry: each stage's contract, declared once beside its code.

A stage module ends with ``STAGES = (Stage(...), ...)``: the subcommand name, the files it reads
and writes (its command-line options), its parameters — each typed and read from one place in
the config — and the function it runs. From that one declaration come

- the ``motonav <stage>`` subcommand and its options (:func:`add_subcommands`, used by
  :mod:`pipeline.cli`),
- the parameters a job gets (:func:`stage_params`, used by :mod:`pipeline.config` and so by the
  Snakefile's ``params`` through :func:`pipeline.workflow.params_json`), and
- the call itself (:func:`run_stage`).

Why :data:`STAGE_MODULES` names the modules instead of importing them: a stage module imports
its numerics (scipy.signal, numba: about 1.8 s for all of them), and a ``motonav`` job should pay
only for the stage it runs. This module imports only the standard library.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

from pipeline.errors import ConfigError
from pipeline.runs import run_survey

#: Subcommand -> the module under ``pipeline/stages/`` that declares it (CLI order).
STAGE_MODULES: dict[str, str] = {
    "simulate": "simulate",
    "simulate-crossbow": "simulate",
    "ingest": "ingest",
    "condition": "condition",
    "calibrate": "calibrate",
    "navigate": "navigate",
    "outages": "outages",
    "score": "score",
    "export-gis": "export_gis",
    "export-foxglove": "export_foxglove",
    "sweep": "sweep",
    "report-run": "report",
    "report-montage": "report",
    "report-outages": "report",
    "report-signals": "report",
    "report-algorithms": "report",
    "model-tracking": "tracking",
    "error-analysis": "error_analysis",
    "lambda-table": "lambda_table",
    "lambda-study-case": "lambda_study",
    "lambda-study": "lambda_study",
    "report-sweep": "report",
    "report-campaign": "report",
}


@dataclass(frozen=True)
class Arg:
    """One file option of a stage's subcommand (an input or an output).

    ``many``: ``"append"`` for a repeated option, ``"*"`` for one option taking several values.
    """

    flag: str
    required: bool = True
    many: Literal["append", "*"] | None = None
    metavar: str | None = None
    help: str | None = None

    def add_to(self, p: argparse.ArgumentParser) -> None:
        kw: dict[str, Any] = {}
        if self.many == "append":
            kw["action"] = "append"
        elif self.many == "*":
            kw["nargs"] = "*"
        if self.many and not self.required:
            kw["default"] = []
        if self.required:
            kw["required"] = True
        if self.metavar:
            kw["metavar"] = self.metavar
        if self.help:
            kw["help"] = self.help
        p.add_argument(self.flag, **kw)


#: A parameter computed from the config and the run id (``None`` for a campaign-level stage).
Derive = Callable[[dict[str, Any], str | None], Any]


@dataclass(frozen=True)
class Param:
    """One parameter: its name in the stage's ``--params`` JSON, its type, and where it comes
    from — a dotted config key (``"ingest.wheel_radius_m"``) or a function of (config, run id).

    ``per_run``: the value depends on the run (the stage then needs ``--run`` by hand).
    """

    name: str
    type: type | tuple[type, ...]
    source: str | Derive
    per_run: bool = False

    def value(self, cfg: dict[str, Any], run_id: str | None) -> Any:
        if callable(self.source):
            return self.source(cfg, run_id)
        node: Any = cfg
        for part in self.source.split("."):
            node = node[part]
        return node

    def check(self, stage: str, value: Any) -> None:
        types = self.type if isinstance(self.type, tuple) else (self.type,)
        if float in types:
            types = (*types, int)  # JSON and YAML write 1.0 as 1
        if not isinstance(value, types) or (isinstance(value, bool) and bool not in types):
            raise ConfigError(
                f"stage {stage}: parameter {self.name} must be "
                f"{' or '.join(t.__name__ for t in types)}, got {type(value).__name__}",
                place=self.name,
            )


def _run_id(cfg: dict[str, Any], run_id: str | None) -> str | None:
    return run_id


def _run(cfg: dict[str, Any], run_id: str | None) -> dict[str, Any]:
    return cfg["runs"][run_id]


def _survey(cfg: dict[str, Any], run_id: str | None) -> dict[str, Any]:
    return run_survey(cfg, run_id)


#: What every per-run stage receives: the run, its survey and the navigate section.
RUN_PARAMS: tuple[Param, ...] = (
    Param("run_id", str, _run_id, per_run=True),
    Param("run", dict, _run, per_run=True),
    Param("survey", dict, _survey, per_run=True),
    Param("navigate", dict, "navigate"),
)


@dataclass(frozen=True)
class Stage:
    """A stage's contract: subcommand ``name``, its file options, its parameters and its call.

    ``call(args, params)`` runs the stage from the parsed options and the parameter dict.
    ``section``: the parameters are that whole config section (not a dict of named ones).
    """

    name: str
    help: str
    call: Callable[[argparse.Namespace, dict[str, Any]], None]
    inputs: tuple[Arg, ...] = ()
    outputs: tuple[Arg, ...] = ()
    params: tuple[Param, ...] = ()
    section: str | None = None
    options: tuple[Arg, ...] = field(default=())

    @property
    def per_run(self) -> bool:
        return any(p.per_run for p in self.params)

    def select(self, cfg: dict[str, Any], run_id: str | None) -> Any:
        """The JSON-able parameters for ``run_id`` (what the Snakefile's rule passes)."""
        if self.section is not None:
            return cfg[self.section]
        if self.per_run and (run_id is None or run_id not in cfg["runs"]):
            raise ConfigError(f"stage {self.name}: give --run, one of {sorted(cfg['runs'])}")
        return {p.name: p.value(cfg, run_id) for p in self.params}

    def check(self, prm: Any) -> None:
        """Refuse ``--params`` JSON with a parameter of the wrong type (a missing one fails
        where the stage reads it, as before the registry)."""
        if self.section is not None:
            if not isinstance(prm, dict):
                raise ConfigError(f"stage {self.name}: --params must be the {self.section} section")
            return
        for p in self.params:
            if prm.get(p.name) is not None:
                p.check(self.name, prm[p.name])


def stage(name: str) -> Stage:
    """The declared stage called ``name`` (importing only its module)."""
    if name not in STAGE_MODULES:
        raise ConfigError(f"unknown stage {name!r}; one of {sorted(STAGE_MODULES)}")
    module = importlib.import_module(f"pipeline.stages.{STAGE_MODULES[name]}")
    for s in module.STAGES:
        if s.name == name:
            return s
    raise LookupError(f"pipeline.stages.{STAGE_MODULES[name]} declares no stage {name!r}")


def stage_params(cfg: dict[str, Any], name: str, run_id: str | None) -> Any:
    """The JSON-able parameters of stage ``name`` for ``run_id``."""
    return stage(name).select(cfg, run_id)


def pairs(items: list[str], what: str = "ALGO=PATH") -> dict[str, str]:
    """``["basic=a.parquet", ...]`` -> ``{"basic": "a.parquet", ...}``."""
    out = {}
    for it in items:
        k, sep, v = it.partition("=")
        if not sep:
            raise ValueError(f"expected {what}, got {it!r}")
        out[k] = v
    return out


def add_subcommands(
    sub: Any, common: Callable[[argparse.ArgumentParser], None], only: str | None = None
) -> None:
    """A subparser per stage, with its file options (only ``only``'s, when given, so a job
    imports just its stage; the others get a bare subparser that is never parsed)."""
    for name in STAGE_MODULES:
        if only is not None and name != only:
            sub.add_parser(name)
            continue
        s = stage(name)
        sp = sub.add_parser(name, help=s.help)
        common(sp)
        for a in (*s.inputs, *s.outputs, *s.options):
            a.add_to(sp)


def run_stage(name: str, args: argparse.Namespace, prm: Any) -> None:
    """Run stage ``name`` on the parsed options and its parameters (type-checked first)."""
    s = stage(name)
    s.check(prm)
    s.call(args, prm)
