"""The report stages: figures of one run, the campaign montage, the λ-sweep figure and the
campaign page. Their code lives in :mod:`pipeline.report`; this module declares their contracts
(:mod:`pipeline.stages.registry`) and imports the plotting code only when a stage runs."""

from __future__ import annotations

import argparse
from typing import Any

from pipeline.runs import run_survey
from pipeline.stages.registry import RUN_PARAMS, Arg, Param, Stage, pairs


def _tyre_lambda(cfg: dict[str, Any], run_id: str | None) -> float | None:
    """The tyre model's λ, drawn on the sweep figures when the campaign has a simulated run."""
    from pipeline.campaign import tyre_lambda

    if not any("simulate" in r for r in cfg["runs"].values()):
        return None
    return tyre_lambda(cfg["simulation"])


def _run_surveys(cfg: dict[str, Any], run_id: str | None) -> dict[str, dict[str, Any]]:
    return {r: run_survey(cfg, r) for r in cfg["runs"]}


_PATHS = Arg("--path", many="append", metavar="ALGO=PATH")
_WHEEL = Param("wheel_radius_m", float, "ingest.wheel_radius_m")
_TYRE = Param("tyre_lambda", float, _tyre_lambda)


def _run_paths(a: argparse.Namespace, p: dict[str, Any]) -> None:
    from pipeline.report.figures import figure_run_paths

    figure_run_paths(
        pairs(a.path), a.reference, a.signals, a.out, p["run_id"], p["run"], p["survey"]
    )


def _signals(a: argparse.Namespace, p: dict[str, Any]) -> None:
    from pipeline.report.figures import figure_run_signals

    figure_run_signals(
        a.imu, a.signals, a.speed, a.wheel_ticks, a.out, p["run_id"], p["wheel_radius_m"]
    )


def _algorithms(a: argparse.Namespace, p: dict[str, Any]) -> None:
    from pipeline.report.figures import figure_run_algorithms

    figure_run_algorithms(pairs(a.path), a.reference, a.out, p["run_id"], p["run"], p["survey"])


def _montage(a: argparse.Namespace, p: dict[str, Any]) -> None:
    from pipeline.report.figures import figure_campaign_montage

    paths: dict[str, dict[str, str]] = {}
    for item in a.run_paths:
        run, sep, rest = item.partition(":")
        if not sep:
            raise ValueError(f"expected RUN:ALGO=PATH, got {item!r}")
        paths.setdefault(run, {}).update(pairs([rest]))
    figure_campaign_montage(p["runs"], paths, a.out, p["survey"], p.get("run_surveys"))


def _sweep(a: argparse.Namespace, p: dict[str, Any]) -> None:
    from pipeline.report.figures import sweep_table_and_figure

    sweep_table_and_figure(a.sweep, a.out_table, a.out_figure, p)


def _outages(a: argparse.Namespace, p: dict[str, Any]) -> None:
    from pipeline.report.outage_figure import outage_figure

    outage_figure(a.outages, a.out)


def _campaign(a: argparse.Namespace, p: dict[str, Any]) -> None:
    from pipeline.report.html import campaign_report

    campaign_report(
        a.metrics,
        a.figure,
        a.sweep_table,
        a.sweep_figure,
        a.out_dir,
        p,
        a.out_table,
        qa=a.qa,
        conditions=a.condition,
        gis=a.gis,
        foxglove=a.foxglove,
        montage=a.montage,
        extra_json=a.extra_json,
        extra_figures=a.extra_figure,
    )


STAGES = (
    Stage(
        name="report-run",
        help="figure of one run's paths over the survey",
        inputs=(_PATHS, Arg("--reference"), Arg("--signals")),
        outputs=(Arg("--out"),),
        params=RUN_PARAMS,
        call=_run_paths,
    ),
    Stage(
        name="report-outages",
        help="GNSS-outage score against outage length, per run and for the campaign",
        inputs=(Arg("--outages", many="append", metavar="TABLE"),),
        outputs=(Arg("--out"),),
        params=(),
        call=_outages,
    ),
    Stage(
        name="report-montage",
        help="every run's paths over the survey (thesis Fig. 15)",
        inputs=(Arg("--run-paths", many="append", metavar="RUN:ALGO=PATH"),),
        outputs=(Arg("--out"),),
        params=(
            Param("runs", dict, "runs"),
            Param("survey", dict, "survey"),
            Param("run_surveys", dict, _run_surveys),
        ),
        call=_montage,
    ),
    Stage(
        name="report-signals",
        help="raw against filtered signals and speed sources (Figs. 9, 10, 11, 16)",
        inputs=(Arg("--imu"), Arg("--signals"), Arg("--speed"), Arg("--wheel-ticks")),
        outputs=(Arg("--out"),),
        params=(*RUN_PARAMS, _WHEEL),
        call=_signals,
    ),
    Stage(
        name="report-algorithms",
        help="Euler angles, roll and Basic against Simplified (Figs. 12, 13, 14)",
        inputs=(_PATHS, Arg("--reference")),
        outputs=(Arg("--out"),),
        params=(*RUN_PARAMS, _WHEEL),
        call=_algorithms,
    ),
    Stage(
        name="report-sweep",
        help="figure of metrics against λ",
        inputs=(Arg("--sweep", many="append"),),
        outputs=(Arg("--out-table"), Arg("--out-figure")),
        params=(
            Param("campaign", dict, "campaign"),
            Param("navigate", dict, "navigate"),
            Param("simulation", dict, "simulation"),
            _TYRE,
        ),
        call=_sweep,
    ),
    Stage(
        name="report-campaign",
        help="campaign HTML page",
        inputs=(
            Arg("--metrics", many="append"),
            Arg("--figure", required=False, many="append"),
            Arg("--sweep-table"),
            Arg("--sweep-figure"),
            Arg("--qa", required=False, many="append"),
            Arg("--condition", required=False, many="append", help="condition.json per run"),
            Arg("--gis", required=False, many="append", help="GeoJSON / GPX exports, linked"),
            Arg(
                "--foxglove", required=False, many="append", help="navigation.mcap per run, linked"
            ),
            Arg("--montage", required=False),
            Arg(
                "--extra-json",
                required=False,
                many="*",
                help="model tracking, error analysis, λ table summaries",
            ),
            Arg(
                "--extra-figure",
                required=False,
                many="*",
                help="further figures, placed by file name",
            ),
        ),
        outputs=(Arg("--out-dir"), Arg("--out-table", help="CSV of every metric row")),
        params=(
            Param("campaign", dict, "campaign"),
            Param("survey", dict, "survey"),
            Param("navigate", dict, "navigate"),
            Param("runs", dict, "runs"),
            Param("sweep", dict, "sweep"),
            _TYRE,
        ),
        call=_campaign,
    ),
)
