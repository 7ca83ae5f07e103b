# motonav workflow: raw logs -> canonical tables -> conditioned signals -> paths -> scores -> reports.
# Rules only; every numeric step is one `motonav <stage>` call (declared in pipeline/stages/;
# see pipeline/stages/registry.py). Output paths come from pipeline/paths.py, resources from
# pipeline.workflow.resources (defaults plus per-rule overrides).
import copy
import json
import os
import re
import shlex

from pipeline import paths as P
from pipeline.runs import SIMULATED_DIR
from pipeline.workflow import (
    calibrated,
    calibration_args,
    calibration_inputs,
    calibration_runs,
    check_runs,
    ingest_inputs,
    lambda_study_cases,
    optional_arg,
    params_json,
    path_variants,
    resources,
    sim_run_pattern,
    simulation_sections,
    validate_config,
    variant_args,
)


# The default campaign unless a --configfile is given; --config KEY=VALUE overrides either (with
# no --configfile it overrides keys of the default campaign, not the whole config).
if not workflow.configfiles:

    configfile: f"{workflow.basedir}/config/config.yaml"


validate_config(config, f"{workflow.basedir}/config/schema.yaml")
config.update(copy.deepcopy(config))  # defaults from the schema are shared objects; own them
check_runs(config)

RUNS = list(config["runs"])
SIM_RUNS = [r for r in RUNS if "simulate" in config["runs"][r]]
# Simulation-only sections (model tracking, error-analysis Monte Carlo, the λ(u, ω) table fitted
# to the simulated truth) run for a simulated campaign, or when asked for.
SIM_SECTIONS = simulation_sections(config)
SIM_INPUTS = (
    {
        "tracking": P.MODEL_TRACKING,
        "tracking_figure": P.MODEL_TRACKING_FIGURE,
        "errors": P.ERROR_ANALYSIS,
        "errors_figure": P.ERROR_FIGURE,
        "lambda_table": P.LAMBDA_TABLE,
        "lambda_figure": P.LAMBDA_FIGURE,
        "lambda_study": P.LAMBDA_STUDY,
        "lambda_study_figure": P.LAMBDA_STUDY_FIGURE,
    }
    if SIM_SECTIONS
    else {}
)
LAMBDA_CASES = lambda_study_cases(config) if SIM_SECTIONS else []
VARIANTS = path_variants(config)
# Issue #27: the GNSS-outage score of every run (an empty table where a run has no reference),
# and the calibration from the reference when calibration.fit asks for one.
OUTAGES = config["outages"]["enabled"]
CALIBRATED = calibrated(config)
# The map figures show the thesis's contrast: Basic against the roll-blind path (Figs. 1, 15).
MAP_VARIANTS = [v for v in ("noroll", "basic") if v in VARIANTS] or VARIANTS[:1]


wildcard_constraints:
    run="[A-Za-z0-9_-]+",


rule all:
    input:
        expand(P.METRICS, run=RUNS),
        P.SWEEP_TABLE,
        P.INDEX,


rule sweep:
    input:
        P.SWEEP_TABLE,
        P.SWEEP_FIGURE,


# The simulate rules produce only the simulated runs' logs: never claim (or, with --forceall,
# delete) another file of raw/simulated/.
rule simulate:
    wildcard_constraints:
        run=sim_run_pattern(config, "mcap"),
    output:
        f"{SIMULATED_DIR}/{{run}}.mcap",
    params:
        p=params_json(config, "simulate"),
    log:
        P.log("simulate"),
    resources:
        **resources(config, "simulate"),
    benchmark:
        P.benchmark("simulate")
    shell:
        "motonav simulate --params {params.p:q} --out {output} 2> {log}"


rule simulate_crossbow:
    wildcard_constraints:
        run=sim_run_pattern(config, "crossbow"),
    output:
        capture=f"{SIMULATED_DIR}/{{run}}.xbow",
        log=f"{SIMULATED_DIR}/{{run}}.companion.csv",
    params:
        p=params_json(config, "simulate-crossbow"),
    log:
        P.log("simulate_crossbow"),
    resources:
        **resources(config, "simulate_crossbow"),
    benchmark:
        P.benchmark("simulate_crossbow")
    shell:
        "motonav simulate-crossbow --params {params.p:q} --out {output.capture} --out-log {output.log} 2> {log}"


rule ingest:
    input:
        unpack(ingest_inputs(config)),
    output:
        imu=P.IMU,
        speed=P.SPEED,
        reference=P.REFERENCE,
        wheel_ticks=P.WHEEL_TICKS,
        qa=P.QA,
    params:
        p=params_json(config, "ingest"),
        out_dir=lambda wc: P.RUN_DIR.format(run=wc.run),
    log:
        P.log("ingest"),
    resources:
        **resources(config, "ingest"),
    benchmark:
        P.benchmark("ingest")
    shell:
        "motonav ingest --params {params.p:q} --input {input.log:q} --out-dir {params.out_dir} 2> {log}"


rule condition:
    input:
        imu=P.IMU,
        speed=P.SPEED,
        wheel_ticks=P.WHEEL_TICKS,
        reference=P.REFERENCE,
    output:
        signals=P.SIGNALS,
        summary=P.CONDITION,
    params:
        p=params_json(config, "condition"),
    log:
        P.log("condition"),
    resources:
        **resources(config, "condition"),
    benchmark:
        P.benchmark("condition")
    shell:
        "motonav condition --params {params.p:q} --imu {input.imu} --speed {input.speed}"
        " --wheel-ticks {input.wheel_ticks} --reference {input.reference} --out {output.signals}"
        " --summary {output.summary} 2> {log}"


rule calibrate:
    input:
        unpack(calibration_inputs(config)),
    output:
        P.CALIBRATION,
    params:
        p=params_json(config, "calibrate"),
        tables=lambda wc, input: calibration_args(
            calibration_runs(config, wc.run), input.signals, input.reference
        ),
    log:
        P.log("calibrate"),
    resources:
        **resources(config, "calibrate"),
    benchmark:
        P.benchmark("calibrate")
    shell:
        "motonav calibrate --params {params.p:q} {params.tables} --out {output} 2> {log}"


rule navigate:
    input:
        unpack(lambda wc: CALIBRATED),
        signals=P.SIGNALS,
        reference=P.REFERENCE,
        wheel_ticks=P.WHEEL_TICKS,
    output:
        P.variant_paths(VARIANTS),
    params:
        p=params_json(config, "navigate"),
        out=lambda wc, output: variant_args("--out", output, VARIANTS),
        cal=lambda wc, input: optional_arg("--calibration", input, "calibration"),
    log:
        P.log("navigate"),
    resources:
        **resources(config, "navigate"),
    benchmark:
        P.benchmark("navigate")
    shell:
        "motonav navigate --params {params.p:q} --signals {input.signals} --reference {input.reference}"
        " --wheel-ticks {input.wheel_ticks} {params.cal} {params.out} 2> {log}"


rule outages:
    input:
        unpack(lambda wc: CALIBRATED),
        imu=P.IMU,
        speed=P.SPEED,
        signals=P.SIGNALS,
        reference=P.REFERENCE,
    output:
        P.OUTAGES,
    params:
        p=params_json(config, "outages"),
        cal=lambda wc, input: optional_arg("--calibration", input, "calibration"),
    log:
        P.log("outages"),
    resources:
        **resources(config, "outages"),
    benchmark:
        P.benchmark("outages")
    shell:
        "motonav outages --params {params.p:q} --imu {input.imu} --speed {input.speed}"
        " --signals {input.signals} --reference {input.reference} {params.cal} --out {output} 2> {log}"


rule report_outages:
    input:
        expand(P.OUTAGES, run=RUNS),
    output:
        report(P.OUTAGES_FIGURE, category="Campaign", labels={"figure": "GNSS outages"}),
    params:
        p=params_json(config, "report-outages"),
        tables=lambda wc, input: " ".join(f"--outages {f}" for f in input),
    log:
        P.log("report_outages", per_run=False),
    resources:
        **resources(config, "report_outages"),
    benchmark:
        P.benchmark("report_outages", per_run=False)
    shell:
        "motonav report-outages --params {params.p:q} {params.tables} --out {output} 2> {log}"


rule score:
    input:
        unpack(lambda wc: CALIBRATED | ({"outages": P.OUTAGES} if OUTAGES else {})),
        paths=P.variant_paths(VARIANTS),
        reference=P.REFERENCE,
    output:
        P.METRICS,
    params:
        p=params_json(config, "score"),
        paths=lambda wc, input: variant_args("--path", input.paths, VARIANTS),
        extra=lambda wc, input: " ".join(
            [optional_arg("--calibration", input, "calibration"), optional_arg("--outages", input, "outages")]
        ),
    log:
        P.log("score"),
    resources:
        **resources(config, "score"),
    benchmark:
        P.benchmark("score")
    shell:
        "motonav score --params {params.p:q} {params.paths} --reference {input.reference} {params.extra}"
        " --out {output} 2> {log}"


rule export_gis:
    input:
        paths=P.variant_paths(VARIANTS),
        reference=P.REFERENCE,
    output:
        geojson=P.GIS.format(run="{run}", ext="geojson"),
        gpx=P.GIS.format(run="{run}", ext="gpx"),
    params:
        p=params_json(config, "export-gis"),
        paths=lambda wc, input: variant_args("--path", input.paths, VARIANTS),
    log:
        P.log("export_gis"),
    resources:
        **resources(config, "export_gis"),
    benchmark:
        P.benchmark("export_gis")
    shell:
        "motonav export-gis --params {params.p:q} {params.paths} --reference {input.reference}"
        " --out-geojson {output.geojson} --out-gpx {output.gpx} 2> {log}"


rule export_foxglove:
    input:
        paths=P.variant_paths(VARIANTS),
        reference=P.REFERENCE,
        signals=P.SIGNALS,
    output:
        P.FOXGLOVE,
    params:
        p=params_json(config, "export-foxglove"),
        paths=lambda wc, input: variant_args("--path", input.paths, VARIANTS),
    log:
        P.log("export_foxglove"),
    resources:
        **resources(config, "export_foxglove"),
    benchmark:
        P.benchmark("export_foxglove")
    shell:
        "motonav export-foxglove --params {params.p:q} {params.paths} --reference {input.reference}"
        " --signals {input.signals} --out {output} 2> {log}"


rule sweep_run:
    input:
        unpack(lambda wc: CALIBRATED),
        imu=P.IMU,
        speed=P.SPEED,
        wheel_ticks=P.WHEEL_TICKS,
        reference=P.REFERENCE,
    output:
        P.RUN_SWEEP,
    params:
        p=params_json(config, "sweep"),
        cal=lambda wc, input: optional_arg("--calibration", input, "calibration"),
    log:
        P.log("sweep"),
    resources:
        **resources(config, "sweep_run"),
    benchmark:
        P.benchmark("sweep_run")
    shell:
        "motonav sweep --params {params.p:q} --imu {input.imu} --speed {input.speed}"
        " --wheel-ticks {input.wheel_ticks} --reference {input.reference} {params.cal} --out {output} 2> {log}"


rule sweep_campaign:
    input:
        expand(P.RUN_SWEEP, run=RUNS),
    output:
        table=P.SWEEP_TABLE,
        figure=report(
            P.SWEEP_FIGURE,
            category="λ sweep",
            labels={"figure": "metrics against λ"},
        ),
    params:
        p=params_json(config, "report-sweep"),
        sweeps=lambda wc, input: " ".join(f"--sweep {s}" for s in input),
    log:
        P.log("sweep_campaign", per_run=False),
    resources:
        **resources(config, "sweep_campaign"),
    benchmark:
        P.benchmark("sweep_campaign", per_run=False)
    shell:
        "motonav report-sweep --params {params.p:q} {params.sweeps} --out-table {output.table}"
        " --out-figure {output.figure} 2> {log}"


rule report_run:
    input:
        paths=P.variant_paths(MAP_VARIANTS),
        reference=P.REFERENCE,
        signals=P.SIGNALS,
    output:
        report(
            P.RUN_PATHS_FIGURE,
            category="Runs",
            labels={"run": "{run}", "figure": "paths over the survey"},
        ),
    params:
        p=params_json(config, "report-run"),
        paths=lambda wc, input: variant_args("--path", input.paths, MAP_VARIANTS),
    log:
        P.log("report_run"),
    resources:
        **resources(config, "report_run"),
    benchmark:
        P.benchmark("report_run")
    shell:
        "motonav report-run --params {params.p:q} {params.paths}"
        " --reference {input.reference} --signals {input.signals} --out {output} 2> {log}"


rule report_signals:
    input:
        imu=P.IMU,
        signals=P.SIGNALS,
        speed=P.SPEED,
        wheel_ticks=P.WHEEL_TICKS,
    output:
        report(
            P.SIGNALS_FIGURE,
            category="Runs",
            labels={"run": "{run}", "figure": "signals (Figs. 9, 10, 11, 16)"},
        ),
    params:
        p=params_json(config, "report-signals"),
    log:
        P.log("report_signals"),
    resources:
        **resources(config, "report_signals"),
    benchmark:
        P.benchmark("report_signals")
    shell:
        "motonav report-signals --params {params.p:q} --imu {input.imu} --signals {input.signals}"
        " --speed {input.speed} --wheel-ticks {input.wheel_ticks} --out {output} 2> {log}"


rule report_algorithms:
    input:
        paths=P.variant_paths(VARIANTS),
        reference=P.REFERENCE,
    output:
        report(
            P.ALGORITHMS_FIGURE,
            category="Runs",
            labels={"run": "{run}", "figure": "algorithms (Figs. 12, 13, 14)"},
        ),
    params:
        p=params_json(config, "report-algorithms"),
        paths=lambda wc, input: variant_args("--path", input.paths, VARIANTS),
    log:
        P.log("report_algorithms"),
    resources:
        **resources(config, "report_algorithms"),
    benchmark:
        P.benchmark("report_algorithms")
    shell:
        "motonav report-algorithms --params {params.p:q} {params.paths} --reference {input.reference}"
        " --out {output} 2> {log}"


rule model_tracking:
    output:
        json=P.MODEL_TRACKING,
        figure=report(P.MODEL_TRACKING_FIGURE, category="Models", labels={"figure": "Figs. 5 and 7"}),
    params:
        p=params_json(config, "model-tracking"),
    log:
        P.log("model_tracking", per_run=False),
    resources:
        **resources(config, "model_tracking"),
    benchmark:
        P.benchmark("model_tracking", per_run=False)
    shell:
        "motonav model-tracking --params {params.p:q} --out-json {output.json} --out-figure {output.figure} 2> {log}"


rule error_analysis:
    output:
        json=P.ERROR_ANALYSIS,
        figure=report(P.ERROR_FIGURE, category="Error analysis", labels={"figure": "Appendix E"}),
    params:
        p=params_json(config, "error-analysis"),
    log:
        P.log("error_analysis", per_run=False),
    resources:
        **resources(config, "error_analysis"),
    benchmark:
        P.benchmark("error_analysis", per_run=False)
    shell:
        "motonav error-analysis --params {params.p:q} --out-json {output.json} --out-figure {output.figure} 2> {log}"


rule lambda_table:
    input:
        signals=expand(P.SIGNALS, run=RUNS),
        reference=expand(P.REFERENCE, run=RUNS),
    output:
        json=P.LAMBDA_TABLE,
        figure=report(P.LAMBDA_FIGURE, category="λ sweep", labels={"figure": "λ(u, ω) table"}),
    params:
        p=params_json(config, "lambda-table"),
        tables=lambda wc, input: " ".join(
            f"--run-tables {r}:{s}:{f}" for r, s, f in zip(RUNS, input.signals, input.reference)
        ),
    log:
        P.log("lambda_table", per_run=False),
    resources:
        **resources(config, "lambda_table"),
    benchmark:
        P.benchmark("lambda_table", per_run=False)
    shell:
        "motonav lambda-table --params {params.p:q} {params.tables}"
        " --out-json {output.json} --out-figure {output.figure} 2> {log}"


# The λ study's cases (each effect off, each parameter at one end, the seed runs) are
# independent re-simulations: lambda_study.cases_per_job of them per job, the jobs side by side;
# rule lambda_study gathers.
rule lambda_study_case:
    wildcard_constraints:
        case="|".join(map(re.escape, LAMBDA_CASES)) or "(?!)",
    output:
        P.LAMBDA_STUDY_CASE,
    params:
        p=params_json(config, "lambda-study-case"),
    log:
        P.log("lambda_study_case", wildcard="case"),
    resources:
        **resources(config, "lambda_study_case"),
    benchmark:
        P.benchmark("lambda_study_case", wildcard="case")
    shell:
        "motonav lambda-study-case --params {params.p:q} --case {wildcards.case} --out {output} 2> {log}"


rule lambda_study:
    input:
        expand(P.LAMBDA_STUDY_CASE, case=LAMBDA_CASES),
    output:
        json=P.LAMBDA_STUDY,
        figure=report(P.LAMBDA_STUDY_FIGURE, category="λ sweep", labels={"figure": "λ decomposition"}),
    params:
        p=params_json(config, "lambda-study"),
        cases=lambda wc, input: " ".join(f"--case-result {f}" for f in input),
    log:
        P.log("lambda_study", per_run=False),
    resources:
        **resources(config, "lambda_study"),
    benchmark:
        P.benchmark("lambda_study", per_run=False)
    shell:
        "motonav lambda-study --params {params.p:q} {params.cases} --out-json {output.json}"
        " --out-figure {output.figure} 2> {log}"


rule report_montage:
    input:
        **{v: expand(P.PATH, run=RUNS, variant=v) for v in MAP_VARIANTS},
        reference=expand(P.REFERENCE, run=RUNS),
    output:
        report(P.MONTAGE, category="Campaign", labels={"figure": "all runs (Fig. 15)"}),
    params:
        p=params_json(config, "report-montage"),
        paths=lambda wc, input: " ".join(
            f"--run-paths {run}:{algo}={path}"
            for algo in ["reference", *MAP_VARIANTS]
            for run, path in zip(RUNS, input[algo])
        ),
    log:
        P.log("report_montage", per_run=False),
    resources:
        **resources(config, "report_montage"),
    benchmark:
        P.benchmark("report_montage", per_run=False)
    shell:
        "motonav report-montage --params {params.p:q} {params.paths} --out {output} 2> {log}"


rule report_campaign:
    input:
        unpack(lambda wc: SIM_INPUTS),
        metrics=expand(P.METRICS, run=RUNS),
        signals_figures=expand(P.SIGNALS_FIGURE, run=RUNS),
        algorithm_figures=expand(P.ALGORITHMS_FIGURE, run=RUNS),
        qa=expand(P.QA, run=RUNS),
        conditions=expand(P.CONDITION, run=RUNS),
        gis=expand(P.GIS, run=RUNS, ext=["geojson", "gpx"]),
        foxglove=expand(P.FOXGLOVE, run=RUNS),
        montage=P.MONTAGE,
        figures=expand(P.RUN_PATHS_FIGURE, run=RUNS),
        sweep_table=P.SWEEP_TABLE,
        sweep_figure=P.SWEEP_FIGURE,
        outages_figure=[P.OUTAGES_FIGURE] if OUTAGES else [],
    output:
        html=report(P.INDEX, category="Campaign", labels={"figure": "campaign report"}),
        table=P.METRICS_TABLE,
    params:
        p=params_json(config, "report-campaign"),
        out_dir=lambda wc, output: os.path.dirname(output.html),
        metrics=lambda wc, input: " ".join(f"--metrics {m}" for m in input.metrics),
        figures=lambda wc, input: " ".join(f"--figure {f}" for f in input.figures),
        qa=lambda wc, input: " ".join(f"--qa {f}" for f in input.qa),
        conditions=lambda wc, input: " ".join(f"--condition {f}" for f in input.conditions),
        gis=lambda wc, input: " ".join(f"--gis {f}" for f in input.gis),
        foxglove=lambda wc, input: " ".join(f"--foxglove {f}" for f in input.foxglove),
        extra_json=lambda wc, input: " ".join(
            input[k] for k in ("tracking", "errors", "lambda_table", "lambda_study") if k in SIM_INPUTS
        ),
        extra_figures=lambda wc, input: " ".join(
            [*input.signals_figures, *input.algorithm_figures, *input.outages_figure]
            + [
                input[k]
                for k in ("tracking_figure", "errors_figure", "lambda_figure", "lambda_study_figure")
                if k in SIM_INPUTS
            ]
        ),
    log:
        P.log("report_campaign", per_run=False),
    resources:
        **resources(config, "report_campaign"),
    benchmark:
        P.benchmark("report_campaign", per_run=False)
    shell:
        "motonav report-campaign --params {params.p:q} {params.metrics} {params.figures} {params.qa}"
        " {params.conditions} {params.gis} {params.foxglove} --montage {input.montage} --extra-json {params.extra_json}"
        " --extra-figure {params.extra_figures}"
        " --sweep-table {input.sweep_table} --sweep-figure {input.sweep_figure} --out-dir {params.out_dir}"
        " --out-table {output.table} 2> {log}"


rule archive:
    input:
        rules.all.input,
        rules.sweep.input,
        P.METRICS_TABLE,
    output:
        P.ARCHIVE,
    params:
        config=lambda wc: json.dumps(config),  # the validated config, key order kept
        configfiles=lambda wc: " ".join(f"--configfile {shlex.quote(str(f))}" for f in workflow.configfiles),
        code=workflow.basedir,
    log:
        P.log("archive", per_run=False),
    resources:
        **resources(config, "archive"),
    benchmark:
        P.benchmark("archive", per_run=False)
    shell:
        "motonav archive --config-json {params.config:q} {params.configfiles}"
        " --code-dir {params.code:q} --out {output} 2> {log}"
