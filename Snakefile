# motonav workflow: raw logs -> canonical tables -> conditioned signals -> paths -> scores -> reports.
# Rules only; every numeric step is one `motonav <stage>` call (see pipeline/cli.py).
import copy
import json
import shlex

from pipeline.workflow import (
    SIMULATED_DIR,
    check_runs,
    mem_mb,
    params_json,
    path_variants,
    run_inputs,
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
        "tracking": "results/model_tracking.json",
        "tracking_figure": "reports/model_tracking.png",
        "errors": "results/error_analysis.json",
        "errors_figure": "reports/error_growth.png",
        "lambda_table": "results/lambda_table.json",
        "lambda_figure": "reports/lambda_table.png",
        "lambda_study": "results/lambda_study.json",
        "lambda_study_figure": "reports/lambda_study.png",
    }
    if SIM_SECTIONS
    else {}
)
VARIANTS = path_variants(config)
# The map figures show the thesis's contrast: Basic against the roll-blind path (Figs. 1, 15).
MAP_VARIANTS = [v for v in ("noroll", "basic") if v in VARIANTS] or VARIANTS[:1]


wildcard_constraints:
    run="[A-Za-z0-9_-]+",


rule all:
    input:
        expand("results/{run}/metrics.json", run=RUNS),
        "results/sweep_lambda.parquet",
        "reports/index.html",


rule sweep:
    input:
        "results/sweep_lambda.parquet",
        "reports/sweep_lambda.png",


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
        "results/logs/simulate/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "simulate"),
        runtime=5,
    benchmark:
        "results/benchmarks/simulate/{run}.tsv"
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
        "results/logs/simulate_crossbow/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "simulate_crossbow"),
        runtime=5,
    benchmark:
        "results/benchmarks/simulate_crossbow/{run}.tsv"
    shell:
        "motonav simulate-crossbow --params {params.p:q} --out {output.capture} --out-log {output.log} 2> {log}"


rule ingest:
    input:
        unpack(run_inputs(config)),
    output:
        imu="results/{run}/imu.parquet",
        speed="results/{run}/speed.parquet",
        reference="results/{run}/reference.parquet",
        wheel_ticks="results/{run}/wheel_ticks.parquet",
        qa="results/{run}/qa.json",
    params:
        p=params_json(config, "ingest"),
    log:
        "results/logs/ingest/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "ingest"),
        runtime=10,
    benchmark:
        "results/benchmarks/ingest/{run}.tsv"
    shell:
        "motonav ingest --params {params.p:q} --input {input.log:q} --out-dir results/{wildcards.run} 2> {log}"


rule condition:
    input:
        imu="results/{run}/imu.parquet",
        speed="results/{run}/speed.parquet",
        wheel_ticks="results/{run}/wheel_ticks.parquet",
        reference="results/{run}/reference.parquet",
    output:
        signals="results/{run}/signals.parquet",
        summary="results/{run}/condition.json",
    params:
        p=params_json(config, "condition"),
    log:
        "results/logs/condition/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "condition"),
        runtime=10,
    benchmark:
        "results/benchmarks/condition/{run}.tsv"
    shell:
        "motonav condition --params {params.p:q} --imu {input.imu} --speed {input.speed}"
        " --wheel-ticks {input.wheel_ticks} --reference {input.reference} --out {output.signals}"
        " --summary {output.summary} 2> {log}"


rule navigate:
    input:
        signals="results/{run}/signals.parquet",
        reference="results/{run}/reference.parquet",
        wheel_ticks="results/{run}/wheel_ticks.parquet",
    output:
        expand("results/{{run}}/path_{variant}.parquet", variant=VARIANTS),
    params:
        p=params_json(config, "navigate"),
        out=lambda wc, output: variant_args("--out", output, VARIANTS),
    log:
        "results/logs/navigate/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "navigate"),
        runtime=10,
    benchmark:
        "results/benchmarks/navigate/{run}.tsv"
    shell:
        "motonav navigate --params {params.p:q} --signals {input.signals} --reference {input.reference}"
        " --wheel-ticks {input.wheel_ticks} {params.out} 2> {log}"


rule score:
    input:
        paths=expand("results/{{run}}/path_{variant}.parquet", variant=VARIANTS),
        reference="results/{run}/reference.parquet",
    output:
        "results/{run}/metrics.json",
    params:
        p=params_json(config, "score"),
        paths=lambda wc, input: variant_args("--path", input.paths, VARIANTS),
    log:
        "results/logs/score/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "score"),
        runtime=5,
    benchmark:
        "results/benchmarks/score/{run}.tsv"
    shell:
        "motonav score --params {params.p:q} {params.paths} --reference {input.reference} --out {output} 2> {log}"


rule export_gis:
    input:
        paths=expand("results/{{run}}/path_{variant}.parquet", variant=VARIANTS),
        reference="results/{run}/reference.parquet",
    output:
        geojson="results/{run}/paths.geojson",
        gpx="results/{run}/paths.gpx",
    params:
        p=params_json(config, "export-gis"),
        paths=lambda wc, input: variant_args("--path", input.paths, VARIANTS),
    log:
        "results/logs/export_gis/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "export_gis"),
        runtime=5,
    benchmark:
        "results/benchmarks/export_gis/{run}.tsv"
    shell:
        "motonav export-gis --params {params.p:q} {params.paths} --reference {input.reference}"
        " --out-geojson {output.geojson} --out-gpx {output.gpx} 2> {log}"


rule export_foxglove:
    input:
        paths=expand("results/{{run}}/path_{variant}.parquet", variant=VARIANTS),
        reference="results/{run}/reference.parquet",
        signals="results/{run}/signals.parquet",
    output:
        "results/{run}/navigation.mcap",
    params:
        p=params_json(config, "export-foxglove"),
        paths=lambda wc, input: variant_args("--path", input.paths, VARIANTS),
    log:
        "results/logs/export_foxglove/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "export_foxglove"),
        runtime=5,
    benchmark:
        "results/benchmarks/export_foxglove/{run}.tsv"
    shell:
        "motonav export-foxglove --params {params.p:q} {params.paths} --reference {input.reference}"
        " --signals {input.signals} --out {output} 2> {log}"


rule sweep_run:
    input:
        imu="results/{run}/imu.parquet",
        speed="results/{run}/speed.parquet",
        wheel_ticks="results/{run}/wheel_ticks.parquet",
        reference="results/{run}/reference.parquet",
    output:
        "results/{run}/sweep_lambda.parquet",
    params:
        p=params_json(config, "sweep"),
    log:
        "results/logs/sweep/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "sweep_run"),
        runtime=15,
    benchmark:
        "results/benchmarks/sweep_run/{run}.tsv"
    shell:
        "motonav sweep --params {params.p:q} --imu {input.imu} --speed {input.speed}"
        " --wheel-ticks {input.wheel_ticks} --reference {input.reference} --out {output} 2> {log}"


rule sweep_campaign:
    input:
        expand("results/{run}/sweep_lambda.parquet", run=RUNS),
    output:
        table="results/sweep_lambda.parquet",
        figure=report(
            "reports/sweep_lambda.png",
            category="λ sweep",
            labels={"figure": "metrics against λ"},
        ),
    params:
        p=params_json(config, "report-sweep"),
        sweeps=lambda wc, input: " ".join(f"--sweep {s}" for s in input),
    log:
        "results/logs/sweep_campaign.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "sweep_campaign"),
        runtime=5,
    benchmark:
        "results/benchmarks/sweep_campaign.tsv"
    shell:
        "motonav report-sweep --params {params.p:q} {params.sweeps} --out-table {output.table}"
        " --out-figure {output.figure} 2> {log}"


rule report_run:
    input:
        paths=expand("results/{{run}}/path_{variant}.parquet", variant=MAP_VARIANTS),
        reference="results/{run}/reference.parquet",
        signals="results/{run}/signals.parquet",
    output:
        report(
            "reports/{run}/paths.png",
            category="Runs",
            labels={"run": "{run}", "figure": "paths over the survey"},
        ),
    params:
        p=params_json(config, "report-run"),
        paths=lambda wc, input: variant_args("--path", input.paths, MAP_VARIANTS),
    log:
        "results/logs/report_run/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "report_run"),
        runtime=5,
    benchmark:
        "results/benchmarks/report_run/{run}.tsv"
    shell:
        "motonav report-run --params {params.p:q} {params.paths}"
        " --reference {input.reference} --signals {input.signals} --out {output} 2> {log}"


rule report_signals:
    input:
        imu="results/{run}/imu.parquet",
        signals="results/{run}/signals.parquet",
        speed="results/{run}/speed.parquet",
        wheel_ticks="results/{run}/wheel_ticks.parquet",
    output:
        report(
            "reports/{run}/signals.png",
            category="Runs",
            labels={"run": "{run}", "figure": "signals (Figs. 9, 10, 11, 16)"},
        ),
    params:
        p=params_json(config, "report-signals"),
    log:
        "results/logs/report_signals/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "report_signals"),
        runtime=5,
    benchmark:
        "results/benchmarks/report_signals/{run}.tsv"
    shell:
        "motonav report-signals --params {params.p:q} --imu {input.imu} --signals {input.signals}"
        " --speed {input.speed} --wheel-ticks {input.wheel_ticks} --out {output} 2> {log}"


rule report_algorithms:
    input:
        paths=expand("results/{{run}}/path_{variant}.parquet", variant=VARIANTS),
        reference="results/{run}/reference.parquet",
    output:
        report(
            "reports/{run}/algorithms.png",
            category="Runs",
            labels={"run": "{run}", "figure": "algorithms (Figs. 12, 13, 14)"},
        ),
    params:
        p=params_json(config, "report-algorithms"),
        paths=lambda wc, input: variant_args("--path", input.paths, VARIANTS),
    log:
        "results/logs/report_algorithms/{run}.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "report_algorithms"),
        runtime=5,
    benchmark:
        "results/benchmarks/report_algorithms/{run}.tsv"
    shell:
        "motonav report-algorithms --params {params.p:q} {params.paths} --reference {input.reference}"
        " --out {output} 2> {log}"


rule model_tracking:
    output:
        json="results/model_tracking.json",
        figure=report("reports/model_tracking.png", category="Models", labels={"figure": "Figs. 5 and 7"}),
    params:
        p=params_json(config, "model-tracking"),
    log:
        "results/logs/model_tracking.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "model_tracking"),
        runtime=10,
    benchmark:
        "results/benchmarks/model_tracking.tsv"
    shell:
        "motonav model-tracking --params {params.p:q} --out-json {output.json} --out-figure {output.figure} 2> {log}"


rule error_analysis:
    output:
        json="results/error_analysis.json",
        figure=report("reports/error_growth.png", category="Error analysis", labels={"figure": "Appendix E"}),
    params:
        p=params_json(config, "error-analysis"),
    log:
        "results/logs/error_analysis.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "error_analysis"),
        runtime=5,
    benchmark:
        "results/benchmarks/error_analysis.tsv"
    shell:
        "motonav error-analysis --params {params.p:q} --out-json {output.json} --out-figure {output.figure} 2> {log}"


rule lambda_table:
    input:
        signals=expand("results/{run}/signals.parquet", run=RUNS),
        reference=expand("results/{run}/reference.parquet", run=RUNS),
    output:
        json="results/lambda_table.json",
        figure=report("reports/lambda_table.png", category="λ sweep", labels={"figure": "λ(u, ω) table"}),
    params:
        p=params_json(config, "lambda-table"),
        tables=lambda wc, input: " ".join(
            f"--run-tables {r}:{s}:{f}" for r, s, f in zip(RUNS, input.signals, input.reference)
        ),
    log:
        "results/logs/lambda_table.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "lambda_table"),
        runtime=10,
    benchmark:
        "results/benchmarks/lambda_table.tsv"
    shell:
        "motonav lambda-table --params {params.p:q} {params.tables}"
        " --out-json {output.json} --out-figure {output.figure} 2> {log}"


rule lambda_study:
    output:
        json="results/lambda_study.json",
        figure=report("reports/lambda_study.png", category="λ sweep", labels={"figure": "λ decomposition"}),
    params:
        p=params_json(config, "lambda-study"),
    log:
        "results/logs/lambda_study.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "lambda_study"),
        runtime=10,
    benchmark:
        "results/benchmarks/lambda_study.tsv"
    shell:
        "motonav lambda-study --params {params.p:q} --out-json {output.json} --out-figure {output.figure} 2> {log}"


rule report_montage:
    input:
        **{v: expand(f"results/{{run}}/path_{v}.parquet", run=RUNS) for v in MAP_VARIANTS},
        reference=expand("results/{run}/reference.parquet", run=RUNS),
    output:
        report("reports/campaign_paths.png", category="Campaign", labels={"figure": "all runs (Fig. 15)"}),
    params:
        p=params_json(config, "report-montage"),
        paths=lambda wc, input: " ".join(
            f"--run-paths {run}:{algo}={path}"
            for algo in ["reference", *MAP_VARIANTS]
            for run, path in zip(RUNS, input[algo])
        ),
    log:
        "results/logs/report_montage.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "report_montage"),
        runtime=5,
    benchmark:
        "results/benchmarks/report_montage.tsv"
    shell:
        "motonav report-montage --params {params.p:q} {params.paths} --out {output} 2> {log}"


rule report_campaign:
    input:
        unpack(lambda wc: SIM_INPUTS),
        metrics=expand("results/{run}/metrics.json", run=RUNS),
        signals_figures=expand("reports/{run}/signals.png", run=RUNS),
        algorithm_figures=expand("reports/{run}/algorithms.png", run=RUNS),
        qa=expand("results/{run}/qa.json", run=RUNS),
        conditions=expand("results/{run}/condition.json", run=RUNS),
        gis=expand("results/{run}/paths.{ext}", run=RUNS, ext=["geojson", "gpx"]),
        foxglove=expand("results/{run}/navigation.mcap", run=RUNS),
        montage="reports/campaign_paths.png",
        figures=expand("reports/{run}/paths.png", run=RUNS),
        sweep_table="results/sweep_lambda.parquet",
        sweep_figure="reports/sweep_lambda.png",
    output:
        html=report("reports/index.html", category="Campaign", labels={"figure": "campaign report"}),
        table="results/metrics.csv",
    params:
        p=params_json(config, "report-campaign"),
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
            [*input.signals_figures, *input.algorithm_figures]
            + [
                input[k]
                for k in ("tracking_figure", "errors_figure", "lambda_figure", "lambda_study_figure")
                if k in SIM_INPUTS
            ]
        ),
    log:
        "results/logs/report_campaign.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "report_campaign"),
        runtime=5,
    benchmark:
        "results/benchmarks/report_campaign.tsv"
    shell:
        "motonav report-campaign --params {params.p:q} {params.metrics} {params.figures} {params.qa}"
        " {params.conditions} {params.gis} {params.foxglove} --montage {input.montage} --extra-json {params.extra_json}"
        " --extra-figure {params.extra_figures}"
        " --sweep-table {input.sweep_table} --sweep-figure {input.sweep_figure} --out-dir reports"
        " --out-table {output.table} 2> {log}"


rule archive:
    input:
        rules.all.input,
        rules.sweep.input,
        "results/metrics.csv",
    output:
        "reports/campaign.tar.gz",
    params:
        config=lambda wc: json.dumps(config),  # the validated config, key order kept
        configfiles=lambda wc: " ".join(f"--configfile {shlex.quote(str(f))}" for f in workflow.configfiles),
        code=workflow.basedir,
    log:
        "results/logs/archive.log",
    threads: 1
    resources:
        mem_mb=mem_mb(config, "archive"),
        runtime=10,
    benchmark:
        "results/benchmarks/archive.tsv"
    shell:
        "motonav archive --config-json {params.config:q} {params.configfiles}"
        " --code-dir {params.code:q} --out {output} 2> {log}"
