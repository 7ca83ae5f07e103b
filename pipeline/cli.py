"""``motonav``: one subcommand per workflow stage, so each runs and tests outside Snakemake.

Stage parameters arrive as JSON (the validated config section), which is what the Snakefile
passes; ``--config`` with a YAML file and a run id works by hand.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


def _load_config(path: str) -> dict[str, Any]:
    from pipeline.config import load_config

    return load_config(path)


def _params(args: argparse.Namespace) -> dict[str, Any]:
    if args.params:
        return json.loads(args.params)
    cfg = _load_config(args.config)
    return cfg


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="motonav", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)

    def add(name: str, help_: str) -> argparse.ArgumentParser:
        sp = sub.add_parser(name, help=help_)
        sp.add_argument("--params", help="stage parameters as JSON (what the Snakefile passes)")
        sp.add_argument(
            "--config",
            default="config/config.yaml",
            help="campaign config (when --params is not given)",
        )
        sp.add_argument("--run", help="run id (with --config)")
        return sp

    sp = sub.add_parser(
        "init",
        help="write a campaign config for real logs (topics, rest, bias, clock offsets, mounting)",
    )
    sp.add_argument("logs", nargs="+", help="MCAP logs (or Crossbow captures with --companion)")
    sp.add_argument("-o", "--out", help="config file to write (default: print it)")
    sp.add_argument(
        "--companion", action="append", default=[], help="companion log of a Crossbow capture"
    )
    sp.add_argument("--name", help="campaign name (default: the first log's folder)")
    sp = add("simulate", "write a simulated run as ROS 2 MCAP")
    sp.add_argument("--out", required=True)
    sp = add(
        "simulate-crossbow", "write a simulated run as a Crossbow serial capture plus companion log"
    )
    sp.add_argument("--out", required=True)
    sp.add_argument("--out-log", required=True)
    sp = add("ingest", "MCAP log -> imu, speed, reference tables")
    sp.add_argument("--input", required=True)
    sp.add_argument("--out-dir", required=True)
    sp = add("condition", "filter, rest intervals, gyro bias -> signals table")
    sp.add_argument("--imu", required=True)
    sp.add_argument("--speed", required=True)
    sp.add_argument("--out", required=True)
    sp.add_argument("--summary", required=True)
    sp.add_argument("--wheel-ticks")
    sp.add_argument("--reference", help="reference table (read when condition.use_reference)")
    sp = add("navigate", "signals -> path tables (Basic, No-roll, Simplified, Complete, Refined)")
    sp.add_argument("--signals", required=True)
    sp.add_argument("--reference", required=True)
    sp.add_argument("--wheel-ticks")
    sp.add_argument("--out", action="append", required=True, metavar="ALGO=PATH")
    sp = add("score", "paths -> metrics against the survey")
    sp.add_argument("--path", action="append", required=True, metavar="ALGO=PATH")
    sp.add_argument("--reference", required=True)
    sp.add_argument("--out", required=True)
    sp = add("export-gis", "paths, reference and survey as GeoJSON and GPX (WGS-84 if known)")
    sp.add_argument("--path", action="append", required=True, metavar="ALGO=PATH")
    sp.add_argument("--reference", required=True)
    sp.add_argument("--out-geojson", required=True)
    sp.add_argument("--out-gpx", required=True)
    sp = add("export-foxglove", "paths, reference, signals and survey as one MCAP for Foxglove")
    sp.add_argument("--path", action="append", required=True, metavar="ALGO=PATH")
    sp.add_argument("--reference", required=True)
    sp.add_argument("--signals", required=True)
    sp.add_argument("--out", required=True)
    sp = add("sweep", "the λ grid, roll models, algorithms and cutoffs of one run, scored")
    for name in ("imu", "speed", "wheel-ticks", "reference"):
        sp.add_argument(f"--{name}", required=True)
    sp.add_argument("--out", required=True)
    sp = add("report-run", "figure of one run's paths over the survey")
    sp.add_argument("--path", action="append", required=True, metavar="ALGO=PATH")
    sp.add_argument("--reference", required=True)
    sp.add_argument("--signals", required=True)
    sp.add_argument("--out", required=True)
    sp = add("report-montage", "every run's paths over the survey (thesis Fig. 15)")
    sp.add_argument("--run-paths", action="append", required=True, metavar="RUN:ALGO=PATH")
    sp.add_argument("--out", required=True)
    sp = add(
        "report-signals", "raw against filtered signals and speed sources (Figs. 9, 10, 11, 16)"
    )
    for name in ("imu", "signals", "speed", "wheel-ticks", "out"):
        sp.add_argument(f"--{name}", required=True)
    sp = add(
        "report-algorithms", "Euler angles, roll and Basic against Simplified (Figs. 12, 13, 14)"
    )
    sp.add_argument("--path", action="append", required=True, metavar="ALGO=PATH")
    sp.add_argument("--reference", required=True)
    sp.add_argument("--out", required=True)
    sp = add("model-tracking", "Basic Algorithm on the CDLF weave and a city block (Figs. 5, 7)")
    sp.add_argument("--out-json", required=True)
    sp.add_argument("--out-figure", required=True)
    sp = add("error-analysis", "gyro budget of eq. E.17 and Monte-Carlo error growth (Appendix E)")
    sp.add_argument("--out-json", required=True)
    sp.add_argument("--out-figure", required=True)
    sp = add("lambda-table", "λ(u, ω) table fitted on the truth, leave-one-run-out validated")
    sp.add_argument("--run-tables", action="append", required=True, metavar="RUN:SIGNALS:REFERENCE")
    sp.add_argument("--out-json", required=True)
    sp.add_argument("--out-figure", required=True)
    sp = add(
        "lambda-study", "λ* with each simulated effect off, parameter sensitivity, cw/ccw seeds"
    )
    sp.add_argument("--out-json", required=True)
    sp.add_argument("--out-figure", required=True)
    sp = add("report-sweep", "figure of metrics against λ")
    sp.add_argument("--sweep", action="append", required=True)
    sp.add_argument("--out-table", required=True)
    sp.add_argument("--out-figure", required=True)
    sp = add("report-campaign", "campaign HTML page")
    sp.add_argument("--metrics", action="append", required=True)
    sp.add_argument("--figure", action="append", default=[])
    sp.add_argument("--sweep-table", required=True)
    sp.add_argument("--sweep-figure", required=True)
    sp.add_argument("--qa", action="append", default=[])
    sp.add_argument("--condition", action="append", default=[], help="condition.json per run")
    sp.add_argument("--gis", action="append", default=[], help="GeoJSON / GPX exports, linked")
    sp.add_argument(
        "--foxglove", action="append", default=[], help="navigation.mcap per run, linked"
    )
    sp.add_argument("--montage")
    sp.add_argument(
        "--extra-json",
        nargs="*",
        default=[],
        help="model tracking, error analysis, λ table summaries",
    )
    sp.add_argument(
        "--extra-figure", nargs="*", default=[], help="further figures, placed by file name"
    )
    sp.add_argument("--out-dir", required=True)
    sp.add_argument("--out-table", required=True, help="CSV of every metric row")
    sp = sub.add_parser(
        "budget", help="gyro error allowed for a lateral error after a distance (eq. E.17)"
    )
    sp.add_argument(
        "--lateral-error",
        type=float,
        required=True,
        metavar="M",
        help="allowed lateral error e_y [m]",
    )
    sp.add_argument(
        "--distance", type=float, required=True, metavar="M", help="distance travelled D [m]"
    )
    sp.add_argument(
        "--speed", type=float, required=True, metavar="M/S", help="constant speed v [m/s]"
    )
    sp = sub.add_parser(
        "inspect", help="topics, types, counts, rates and time span of an MCAP file"
    )
    sp.add_argument("file")

    from pipeline.archive import add_arguments as add_archive_arguments

    add_archive_arguments(
        sub.add_parser("archive", help="one byte-reproducible archive of the campaign")
    )
    args = p.parse_args(argv)
    try:
        return _dispatch(args)
    except (ValueError, OSError) as e:
        print(f"motonav {args.cmd}: error: {e}", file=sys.stderr)
        return 2


def _pairs(items: list[str]) -> dict[str, str]:
    out = {}
    for it in items:
        k, sep, v = it.partition("=")
        if not sep:
            raise ValueError(f"expected ALGO=PATH, got {it!r}")
        out[k] = v
    return out


def _dispatch(args: argparse.Namespace) -> int:
    if args.cmd == "budget":
        import numpy as np

        from pipeline.core.error_budget import gyro_error_allowed

        a = gyro_error_allowed(args.lateral_error, args.distance, args.speed)
        print(
            f"lateral error below {args.lateral_error:g} m after {args.distance:g} m at {args.speed:g} m/s "
            f"({a.duration_s:.1f} s) needs (eq. E.17):"
        )
        print(
            f"  |∫ δω₃ dt| < {a.integrated_rad * 1e3:.3f} mrad = {np.rad2deg(a.integrated_rad):.4f}°"
        )
        bias = np.rad2deg(a.bias_rad_s)
        print(f"  a constant gyro bias below {bias:.5f} °/s = {bias * 3600:.1f} °/h")
        return 0
    if args.cmd == "inspect":
        from pipeline.io.mcap_ros2 import inspect

        rows = inspect(args.file)
        print(f"{'topic':<28} {'schema':<40} {'count':>9} {'rate_hz':>9} {'span_s':>9}")
        for r in rows:
            span = (
                (r["t_end_ns"] - r["t_start_ns"]) * 1e-9
                if r["t_start_ns"] is not None
                else float("nan")
            )
            print(
                f"{r['topic']:<28} {r['schema']:<40} {r['message_count']:>9} {r['rate_hz'] or 0:>9.2f} {span:>9.2f}"
            )
        return 0
    if args.cmd == "init":
        from pipeline.init_campaign import init_campaign

        text = init_campaign(
            args.logs,
            args.out,
            args.companion,
            args.name,
            echo=lambda line: print(line, file=sys.stderr if not args.out else sys.stdout),
        )
        if not args.out:
            print(text, end="")
        return 0
    if args.cmd == "archive":
        from pipeline.archive import run as archive

        return archive(args)
    prm = _params(args)
    if not args.params:  # a full config by hand: select the run's pieces like the Snakefile does
        from pipeline.config import stage_params

        prm = stage_params(prm, args.cmd, args.run)
    if args.cmd == "simulate":
        from pipeline.stages.simulate import simulate_run

        simulate_run(
            args.out,
            prm["run_id"],
            prm["run"],
            prm["survey"],
            prm["simulation"],
            prm["topics"],
            prm["t0_ns"],
        )
    elif args.cmd == "simulate-crossbow":
        from pipeline.stages.simulate import simulate_crossbow

        simulate_crossbow(
            args.out,
            args.out_log,
            prm["run_id"],
            prm["run"],
            prm["survey"],
            prm["simulation"],
            prm["t0_ns"],
        )
    elif args.cmd == "ingest":
        from pipeline.stages.ingest import ingest

        ingest(args.input, args.out_dir, prm["ingest"], prm["run"])
    elif args.cmd == "condition":
        from pipeline.stages.condition import condition_run

        condition_run(
            args.imu,
            args.speed,
            args.out,
            args.summary,
            prm["condition"],
            args.wheel_ticks,
            prm["wheel_radius_m"],
            args.reference,
        )
    elif args.cmd == "navigate":
        from pipeline.stages.navigate import navigate_run

        navigate_run(
            args.signals,
            args.reference,
            _pairs(args.out),
            prm["run"],
            prm["survey"],
            prm["navigate"],
            args.wheel_ticks,
        )
    elif args.cmd == "export-gis":
        from pipeline.stages.export_gis import export_gis

        export_gis(_pairs(args.path), args.reference, prm, args.out_geojson, args.out_gpx)
    elif args.cmd == "export-foxglove":
        from pipeline.stages.export_foxglove import export_foxglove

        export_foxglove(_pairs(args.path), args.reference, args.signals, prm, args.out)
    elif args.cmd == "score":
        from pipeline.stages.score import score_paths

        score_paths(
            _pairs(args.path),
            args.reference,
            args.out,
            prm["run_id"],
            prm["run"],
            prm["survey"],
            prm["navigate"],
            prm["score"],
        )
    elif args.cmd == "sweep":
        from pipeline.stages.sweep import sweep_run

        tables = {
            "imu": args.imu,
            "speed": args.speed,
            "wheel_ticks": args.wheel_ticks,
            "reference": args.reference,
        }
        sweep_run(
            tables,
            args.out,
            prm["run_id"],
            prm["run"],
            prm["survey"],
            prm["navigate"],
            prm["sweep"],
            prm["condition"],
            prm["wheel_radius_m"],
            prm.get("score"),
        )
    elif args.cmd == "report-run":
        from pipeline.report.figures import figure_run_paths

        figure_run_paths(
            _pairs(args.path),
            args.reference,
            args.signals,
            args.out,
            prm["run_id"],
            prm["run"],
            prm["survey"],
        )
    elif args.cmd == "report-signals":
        from pipeline.report.figures import figure_run_signals

        figure_run_signals(
            args.imu,
            args.signals,
            args.speed,
            args.wheel_ticks,
            args.out,
            prm["run_id"],
            prm["wheel_radius_m"],
        )
    elif args.cmd == "report-algorithms":
        from pipeline.report.figures import figure_run_algorithms

        figure_run_algorithms(
            _pairs(args.path), args.reference, args.out, prm["run_id"], prm["run"], prm["survey"]
        )
    elif args.cmd == "model-tracking":
        from pipeline.stages.tracking import model_tracking

        model_tracking(args.out_json, args.out_figure)
    elif args.cmd == "error-analysis":
        from pipeline.stages.error_analysis import error_analysis

        error_analysis(args.out_json, args.out_figure, prm)
    elif args.cmd == "lambda-study":
        from pipeline.stages.lambda_study import lambda_study

        lambda_study(prm, args.out_json, args.out_figure)
    elif args.cmd == "lambda-table":
        from pipeline.stages.lambda_table import lambda_table_cv

        runs = {}
        for item in args.run_tables:
            rid, sig, ref = item.split(":")
            runs[rid] = {"signals": sig, "reference": ref}
        lambda_table_cv(
            runs,
            args.out_json,
            args.out_figure,
            prm["runs"],
            prm["survey"],
            prm["navigate"],
        )
    elif args.cmd == "report-montage":
        from pipeline.report.figures import figure_campaign_montage

        paths: dict[str, dict[str, str]] = {}
        for item in args.run_paths:
            run, sep, rest = item.partition(":")
            if not sep:
                raise ValueError(f"expected RUN:ALGO=PATH, got {item!r}")
            paths.setdefault(run, {}).update(_pairs([rest]))
        figure_campaign_montage(prm["runs"], paths, args.out, prm["survey"], prm.get("run_surveys"))
    elif args.cmd == "report-sweep":
        from pipeline.report.figures import sweep_table_and_figure

        sweep_table_and_figure(args.sweep, args.out_table, args.out_figure, prm)
    elif args.cmd == "report-campaign":
        from pipeline.report.html import campaign_report

        campaign_report(
            args.metrics,
            args.figure,
            args.sweep_table,
            args.sweep_figure,
            args.out_dir,
            prm,
            args.out_table,
            qa=args.qa,
            conditions=args.condition,
            gis=args.gis,
            foxglove=args.foxglove,
            montage=args.montage,
            extra_json=args.extra_json,
            extra_figures=args.extra_figure,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
