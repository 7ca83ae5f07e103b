"""Stage ``lambda_study``: why the best constant λ differs from the tyre geometry's (#16 item 4).

The campaign's simulated runs are re-simulated in memory (:mod:`pipeline.stages.in_memory`: the
simulate stage's models and random streams, conditioned by the condition stage's code) and the
best constant λ* is found on the sweep's objective — the mean over runs of the Basic
Algorithm's XTE RMS against the survey (:func:`pipeline.core.sweep.sweep_lambda`) — for:

* **decomposition**: every effect of ``simulation.effects`` that the simulator models switched off
  in turn, and all of them off; Δλ* against all on says how much of the gap between the
  steady-turn tyre λ (tan φ / tan φ₀, :func:`pipeline.campaign.tyre_lambda`) and λ* each one
  carries. The effects do not add: each Δλ* is measured with the others on.
* **sensitivity**: each uncertain model parameter moved by its stated uncertainty, λ* at both ends.
* **direction**: one run template per direction driven with ``seeds_per_direction`` different
  seeds (route wander, IMU unit, speed circuit); whether the cw-vs-ccw difference of the per-run
  λ* is larger than the seed-to-seed spread (Welch's t test and a bootstrap interval).
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import SIM_EFFECTS, start_pose, survey_from_config, tyre_lambda
from pipeline.stages.registry import Arg, Param, Stage

#: The effects measured: every switch of ``simulation.effects``.
MODELLED_EFFECTS = SIM_EFFECTS

#: (label, ``simulation`` key (``section.key`` for a nested one) or "speed_scale", relative
#: change) of the sensitivity table. Geometry and tyre priors at ±10 %, the rider's gains at
#: ±20 %; the speed circuit's calibration at ±1 % (the 1–2 % σ of issue #16).
SENSITIVITY = (
    ("centre-of-mass height h", "com_height_m", 0.10),
    ("front crown radius", "crown_radius_front_m", 0.10),
    ("rear crown radius", "crown_radius_rear_m", 0.10),
    ("sideslip per g", "sideslip_per_g_rad", 0.10),
    # The rider's gains are assumptions (pipeline.sim.vehicle.RiderParams): how far the lean
    # leads the turn, and so λ*, follows them.
    ("rider preview time", "rider.preview_s", 0.20),
    ("rider lean-loop bandwidth", "rider.lean_natural_freq_rad_s", 0.20),
    ("rider lean-loop damping", "rider.lean_damping_ratio", 0.20),
    ("speed calibration", "speed_scale", 0.01),
)


def lambda_grid(step: float, lo: float = 0.7, hi: float = 1.7) -> np.ndarray:
    return np.round(np.arange(lo, hi + 1e-9, step), 9)


def run_objective(
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    sim: dict[str, Any],
    condition: dict[str, Any],
    wheel_radius_m: float,
    max_roll: float,
    lambdas: np.ndarray,
    speed_scales: tuple[float, ...] = (1.0,),
) -> list[np.ndarray]:
    """XTE RMS of one simulated run for every λ of ``lambdas``, one array per speed scale of
    ``speed_scales`` (the speed circuit's output × the scale, see
    :func:`pipeline.stages.in_memory.simulate_signals`; the run is simulated once for all)."""
    from pipeline.core.metrics import distance_travelled, first_lap_index
    from pipeline.core.sweep import sweep_lambda
    from pipeline.stages.in_memory import condition_tables, simulate_tables

    tables = simulate_tables(run, survey_cfg, sim)
    survey = survey_from_config(survey_cfg)
    out = []
    for scale in speed_scales:
        sig = condition_tables(tables, condition, wheel_radius_m, speed_scale=scale)
        t, u, w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
        dist = distance_travelled(t, u)
        m = sweep_lambda(
            t, u, w, start_pose(run, survey), lambdas, survey, run["direction"], dist,
            first_lap_index(dist, survey.perimeter_m), max_roll=max_roll,
        )  # fmt: skip
        out.append(m["xte_rms_m"])
    return out


def best_lambda(lambdas: np.ndarray, objective: np.ndarray) -> float:
    return float(lambdas[int(np.nanargmin(objective))])


def study_runs(
    runs: dict[str, dict[str, Any]],
    max_runs: int,
    max_laps: float,
    templates: dict[str, str],
) -> dict[str, dict[str, Any]]:
    """The runs the study re-simulates: at most ``max_runs`` of ``runs`` (0: all), each cut to at
    most ``max_laps`` laps.

    The study re-simulates every run it uses about 28 times (each effect off, each parameter at
    both ends), so its cost grows with runs × length: a 96-run campaign, or one of 40-minute
    runs, would make it the campaign's longest job by far (bench_campaign_scale.py), while λ*
    is a property of the simulated machine and rider, not of how many runs the campaign has.
    The pick is deterministic and keeps both directions: half of ``max_runs`` from each
    direction (the larger half to the direction with more runs), the seed template of that
    direction first, the rest evenly spaced in config order. A campaign within both limits is
    used as it is.
    """
    if max_runs < 0 or max_laps <= 0:
        raise ValueError(f"max_runs={max_runs} must be >= 0 and max_laps={max_laps} > 0")
    picked = list(runs)
    if 0 < max_runs < len(runs):
        by_dir: dict[str, list[str]] = {}
        for r, v in runs.items():
            by_dir.setdefault(v["direction"], []).append(r)
        order = sorted(by_dir, key=lambda d: (-len(by_dir[d]), d))
        quota = {d: max_runs // len(order) for d in order}
        for d in order[: max_runs % len(order)]:
            quota[d] += 1
        keep: set[str] = set()
        for d in order:
            ids, k = by_dir[d], min(quota[d], len(by_dir[d]))
            if k == 0:
                continue
            first = templates.get(d) if templates.get(d) in ids else ids[0]
            rest = [r for r in ids if r != first]
            pos = np.round(np.linspace(0, len(rest) - 1, k - 1)).astype(int) if k > 1 else []
            keep |= {first, *(rest[i] for i in pos)}
        picked = [r for r in runs if r in keep]
    out = {}
    for r in picked:
        v = runs[r]
        if float(v["simulate"]["laps"]) > max_laps:
            v = copy.deepcopy(v)
            v["simulate"]["laps"] = max_laps
        out[r] = v
    return out


class Campaign:
    """The study's view of the config: simulated block runs and how to score them."""

    def __init__(self, p: dict[str, Any]) -> None:
        self.study = p["lambda_study"]
        block = {
            r: v
            for r, v in p["runs"].items()
            if "simulate" in v and v["simulate"].get("route", "block") == "block"
        }
        self.runs = study_runs(
            block,
            int(self.study["max_runs"]),
            float(self.study["max_laps"]),
            self.study.get("seed_templates") or {},
        )
        #: Simulated block runs of the campaign the study leaves out (``max_runs``).
        self.left_out = [r for r in block if r not in self.runs]
        self.survey_cfg = p["survey"]
        self.sim = p["simulation"]
        self.condition = p["condition"]
        self.wheel_radius_m = p["wheel_radius_m"]
        self.max_roll = float(np.deg2rad(p["navigate"]["max_roll_deg"]))
        self.lambdas = lambda_grid(self.study["lambda_step"])

    def objectives(
        self, sim: dict[str, Any] | None = None, speed_scales: tuple[float, ...] = (1.0,)
    ) -> list[dict[str, np.ndarray]]:
        """Each run's objective (XTE RMS over the λ grid), one dict per speed scale."""
        per = {
            r: run_objective(
                v,
                self.survey_cfg,
                sim or self.sim,
                self.condition,
                self.wheel_radius_m,
                self.max_roll,
                self.lambdas,
                speed_scales,
            )
            for r, v in self.runs.items()
        }
        return [{r: o[k] for r, o in per.items()} for k in range(len(speed_scales))]

    def lambda_star(self, per: dict[str, np.ndarray]) -> dict[str, Any]:
        """λ* of the campaign (mean objective over its runs) and of each run, from the runs'
        objectives ``per``."""
        mean = np.mean(list(per.values()), axis=0)
        return {
            "lambda_star": best_lambda(self.lambdas, mean),
            "xte_rms_m": float(np.nanmin(mean)),
            "per_run": {r: best_lambda(self.lambdas, o) for r, o in per.items()},
        }


def _with_effects(sim: dict[str, Any], off: tuple[str, ...]) -> dict[str, Any]:
    return {**sim, "effects": {**(sim.get("effects") or {}), **dict.fromkeys(off, False)}}


# --- the study's cases -------------------------------------------------------------------------
# Each case is one Snakemake job (rule lambda_study_case) that re-simulates its runs in memory
# and writes every run's objective; the gather (rule lambda_study) reads them all. The study was
# one job of about 300 s on one core (issue #28); its cases are independent, so they run side by
# side on local cores or as separate SLURM jobs. The base case also evaluates the speed
# calibration's ends: they rescale the speed of the same simulated runs (thesis eq. E.2), so
# they cost a conditioning and a sweep each, not a re-simulation.

#: Seed runs of the direction comparison per case job (a seed run is one run: ~1 s of work).
SEEDS_PER_CASE = 5
_SPEED_KEY = "speed_scale"


def _sensitivity_sim(sim: dict[str, Any], key: str, factor: float) -> tuple[dict[str, Any], float]:
    """``sim`` with the parameter ``key`` (``section.key`` for a nested one) × ``factor``, and
    the value it takes."""
    if "." in key:
        sec, sub = key.split(".")
        v = sim[sec][sub] * factor
        return {**sim, sec: {**sim[sec], sub: v}}, v
    v = sim[key] * factor
    return {**sim, key: v}, v


def _speed_scales() -> tuple[float, ...]:
    rel = next(r for _, k, r in SENSITIVITY if k == _SPEED_KEY)
    return (1.0, 1.0 - rel, 1.0 + rel)


def case_ids(p: dict[str, Any]) -> list[str]:
    """The study's case jobs for the parameters ``p`` of stage ``lambda-study`` (none: the
    campaign has no simulated block run with a survey, and the gather says so).

    ``base`` (all effects on, and the speed calibration at both ends), ``off-<effect>`` and
    ``off-all`` (the decomposition), ``sens-<key>-minus|plus`` (the sensitivity, the speed
    calibration's in ``base``), ``seeds-<direction>-<k>`` (the direction comparison,
    :data:`SEEDS_PER_CASE` seed runs each).
    """
    return _case_ids(Campaign(p))


def _case_ids(c: Campaign) -> list[str]:
    if len(c.runs) == 0 or survey_from_config(c.survey_cfg) is None:
        return []
    ids = ["base", *(f"off-{e}" for e in MODELLED_EFFECTS), "off-all"]
    ids += [
        f"sens-{k}-{end}" for _, k, _ in SENSITIVITY if k != _SPEED_KEY for end in ("minus", "plus")
    ]
    n = int(c.study["seeds_per_direction"])
    if n >= 2:
        chunks = range((n + SEEDS_PER_CASE - 1) // SEEDS_PER_CASE)
        ids += [f"seeds-{d}-{k}" for d in ("cw", "ccw") for k in chunks]
    return ids


def _listed(per: dict[str, np.ndarray]) -> dict[str, list[float]]:
    # JSON floats are repr()'s shortest round trip: the gather reads back the same doubles.
    return {r: [float(x) for x in o] for r, o in per.items()}


def run_case(c: Campaign, case: str) -> dict[str, Any]:
    """One case of :func:`case_ids`: every run's objective over the λ grid (JSON-able)."""
    out: dict[str, Any] = {"case": case}
    if case == "base":
        scales = _speed_scales()
        per = c.objectives(speed_scales=scales)
        out["speed_scales"] = {f"{s!r}": _listed(o) for s, o in zip(scales, per, strict=True)}
    elif case.startswith("off-"):
        eff = MODELLED_EFFECTS if case == "off-all" else (case[4:],)
        if not set(eff) <= set(MODELLED_EFFECTS):
            raise ValueError(f"lambda-study case {case!r}: unknown effect")
        out["objectives"] = _listed(c.objectives(_with_effects(c.sim, eff))[0])
    elif case.startswith("sens-"):
        key, _, end = case[5:].rpartition("-")
        row = next((r for r in SENSITIVITY if r[1] == key), None)
        if row is None or key == _SPEED_KEY or end not in ("minus", "plus"):
            raise ValueError(f"lambda-study case {case!r}: not a sensitivity case")
        sim, v = _sensitivity_sim(c.sim, key, 1.0 + (1 if end == "plus" else -1) * row[2])
        out["value"] = v
        out["objectives"] = _listed(c.objectives(sim)[0])
    elif case.startswith("seeds-"):
        d, _, k = case[6:].partition("-")
        rid = _template(c, d)
        out["template"] = rid
        n = int(c.study["seeds_per_direction"])
        seeds = range(int(k) * SEEDS_PER_CASE, min(n, (int(k) + 1) * SEEDS_PER_CASE))
        if rid is not None:
            lam = {}
            for i in seeds:
                run = copy.deepcopy(c.runs[rid])
                run["simulate"]["seed"] = _seed(c, d, i)
                obj = run_objective(
                    run, c.survey_cfg, c.sim, c.condition, c.wheel_radius_m, c.max_roll, c.lambdas
                )[0]
                lam[str(i)] = best_lambda(c.lambdas, obj)
            out["lambda_star"] = lam
    else:
        raise ValueError(f"unknown lambda-study case {case!r}; one of {case_ids_hint()}")
    return out


def case_ids_hint() -> str:
    return (
        "a case (base, off-<effect>, off-all, sens-<key>-minus|plus, seeds-<cw|ccw>-<k>), or "
        "cases-<k> with lambda_study.cases_per_job > 1"
    )


def _seed(c: Campaign, direction: str, k: int) -> int:
    return int(c.study["seed_base"]) + 1000 * (direction == "ccw") + k


def _arrays(per: dict[str, list[float]]) -> dict[str, np.ndarray]:
    """A case file's per-run objectives (JSON lists) as arrays: :func:`_listed` undone."""
    return {r: np.asarray(o, dtype=np.float64) for r, o in per.items()}


def decomposition(c: Campaign, cases: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """λ* with all effects on, each modelled one off in turn, and all of them off."""
    base = c.lambda_star(_base_objectives(cases, 1.0))
    rows = [{"switched_off": "none (all on)", **base, "delta_lambda_star": 0.0}]
    for eff in (*MODELLED_EFFECTS, "all"):
        r = c.lambda_star(_arrays(cases[f"off-{eff}"]["objectives"]))
        label = eff if eff != "all" else "all of them"
        rows.append(
            {
                "switched_off": label,
                **r,
                "delta_lambda_star": r["lambda_star"] - base["lambda_star"],
            }
        )
    return {
        "rows": rows,
        "tyre_lambda_0p3g": tyre_lambda(c.sim, 0.3),
        "tyre_lambda_at_max_lateral_accel": {
            f"{a:g}": tyre_lambda(c.sim, a)
            for a in sorted(
                {c.sim["max_lateral_accel_g"]}
                | {
                    float(v["simulate"]["max_lateral_accel_g"])
                    for v in c.runs.values()
                    if "max_lateral_accel_g" in v["simulate"]
                }
            )
        },
    }


def _base_objectives(cases: dict[str, dict[str, Any]], scale: float) -> dict[str, np.ndarray]:
    return _arrays(cases["base"]["speed_scales"][f"{scale!r}"])


def sensitivity(c: Campaign, cases: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """λ* with each uncertain parameter at its nominal value × (1 ± its relative uncertainty)."""
    rows = []
    for label, key, rel in SENSITIVITY:
        row: dict[str, Any] = {"parameter": label, "key": key, "relative_change": rel}
        for sign, name in ((-1, "minus"), (1, "plus")):
            if key == _SPEED_KEY:
                r = c.lambda_star(_base_objectives(cases, 1.0 + sign * rel))
                row[f"value_{name}"] = 1.0 + sign * rel
            else:
                case = cases[f"sens-{key}-{name}"]
                r = c.lambda_star(_arrays(case["objectives"]))
                row[f"value_{name}"] = case["value"]
            row[f"lambda_star_{name}"] = r["lambda_star"]
        row["dlambda_star_per_unit_change"] = (
            row["lambda_star_plus"] - row["lambda_star_minus"]
        ) / (2 * rel)
        rows.append(row)
    return rows


def welch(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """Welch's t statistic and two-sided p value for mean(a) − mean(b)."""
    from scipy import stats

    res = stats.ttest_ind(a, b, equal_var=False)
    return {"t": float(res.statistic), "p": float(res.pvalue)}


def bootstrap_ci(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator, n: int = 10_000
) -> tuple[float, float]:
    """95 % percentile interval of mean(a) − mean(b), resampling each group."""
    da = rng.choice(a, (n, a.size)).mean(axis=1)
    db = rng.choice(b, (n, b.size)).mean(axis=1)
    lo, hi = np.percentile(da - db, [2.5, 97.5])
    return float(lo), float(hi)


def _template(c: Campaign, direction: str) -> str | None:
    """``lambda_study.seed_templates.<direction>`` if it is a simulated block run that way, else
    the campaign's first such run (None: there is none)."""
    rid = (c.study.get("seed_templates") or {}).get(direction)
    if rid in c.runs and c.runs[rid]["direction"] == direction:
        return rid
    return next((r for r, v in c.runs.items() if v["direction"] == direction), None)


def direction_seeds(c: Campaign, cases: dict[str, dict[str, Any]]) -> dict[str, Any] | None:
    """Per-run λ* of one template run per direction over ``seeds_per_direction`` seeds (None
    without a simulated block run in both directions)."""
    n = int(c.study["seeds_per_direction"])
    out: dict[str, Any] = {"seeds_per_direction": n, "templates": {}, "lambda_star": {}}
    for d in ("cw", "ccw"):
        parts = [v for k, v in cases.items() if k.startswith(f"seeds-{d}-")]
        rid = _template(c, d)
        if rid is None:
            return None
        lam: dict[str, float] = {}
        for part in parts:
            if part["template"] != rid:
                raise ValueError(
                    f"lambda-study case {part['case']}: template {part['template']}, not {rid}"
                )
            lam.update(part["lambda_star"])
        missing = [k for k in range(n) if str(k) not in lam]
        if missing:
            raise ValueError(f"lambda-study: no case gave the {d} seed runs {missing}")
        out["templates"][d] = rid
        out["lambda_star"][d] = [lam[str(k)] for k in range(n)]
    a, b = np.array(out["lambda_star"]["cw"]), np.array(out["lambda_star"]["ccw"])
    rng = np.random.default_rng(int(c.study["seed_base"]))
    lo, hi = bootstrap_ci(a, b, rng)
    out.update(
        {
            "mean_cw": float(a.mean()),
            "mean_ccw": float(b.mean()),
            "sd_cw": float(a.std(ddof=1)),
            "sd_ccw": float(b.std(ddof=1)),
            "difference_cw_minus_ccw": float(a.mean() - b.mean()),
            "welch": welch(a, b),
            "bootstrap_95ci": [lo, hi],
            "exceeds_seed_spread": bool(lo > 0 or hi < 0),
        }
    )
    return out


def case_jobs(p: dict[str, Any]) -> dict[str, list[str]]:
    """The case jobs (rule lambda_study_case): job id -> the cases it runs, in order.

    ``lambda_study.cases_per_job`` consecutive cases share a job (``cases-<k>``): a job's
    start-up (imports, loading the compiled kernels, building the survey's grid) is about 2 s
    against about 3 s of work per case, so the default, 5, runs the default campaign's 30 cases
    in 6 jobs side by side. 1 makes each case its own job, named by it, for a cluster with more
    free cores than the campaign has cases.
    """
    ids = case_ids(p)
    per = int(p["lambda_study"]["cases_per_job"])
    if per < 1:
        raise ValueError(f"lambda_study.cases_per_job must be >= 1, got {per}")
    if per == 1:
        return {k: [k] for k in ids}
    return {f"cases-{j // per}": ids[j : j + per] for j in range(0, len(ids), per)}


def lambda_study_case(p: dict[str, Any], job: str, out_json: str) -> None:
    """Run the cases of job ``job`` (:func:`case_jobs`) and write their objectives to
    ``out_json``."""
    jobs = case_jobs(p)
    if job not in jobs:
        raise ValueError(f"lambda-study case {job!r} is not one of this campaign's: {list(jobs)}")
    c = Campaign(p)
    res = {"cases": [run_case(c, k) for k in jobs[job]]}
    Path(out_json).parent.mkdir(parents=True, exist_ok=True)
    Path(out_json).write_text(json.dumps(res) + "\n")


def lambda_study(
    p: dict[str, Any], out_json: str, out_figure: str, case_files: list[str] | None = None
) -> None:
    """Gather the cases' objectives into ``out_json`` and the figure: the three parts.

    ``case_files``: the case jobs' outputs (rule lambda_study_case); None runs every case here,
    one after the other (what the study did as one job).
    """
    from pipeline.report.figures import figure_lambda_study

    c = Campaign(p)
    out: dict[str, Any] = {
        "objective": "mean over runs of the Basic Algorithm's XTE RMS against the survey",
        "lambda_grid": [float(c.lambdas[0]), float(c.lambdas[-1]), c.study["lambda_step"]],
        "runs": list(c.runs),
        "modelled_effects": list(MODELLED_EFFECTS),
    }
    # Recorded only when a limit bites, so a campaign within both limits writes what it did.
    if c.left_out:
        out["runs_left_out"] = {"max_runs": c.study["max_runs"], "runs": c.left_out}
    cut = [r for r, v in c.runs.items() if v["simulate"] != p["runs"][r]["simulate"]]
    if cut:
        out["laps_cut_to"] = {"max_laps": c.study["max_laps"], "runs": cut}
    ids = _case_ids(c)
    if not ids:
        out["note"] = "no simulated block run with a survey: no λ study"
        Path(out_json).write_text(json.dumps(out, indent=1) + "\n")
        figure_lambda_study(None, out_figure)
        return
    if case_files is None:
        cases = {k: run_case(c, k) for k in ids}
    else:
        cases = {}
        for f in case_files:
            for res in json.loads(Path(f).read_text())["cases"]:
                cases[res["case"]] = res
        missing = sorted(set(ids) - set(cases))
        if missing:
            raise ValueError(f"lambda-study: no --case file for the cases {missing}")
    out["decomposition"] = decomposition(c, cases)
    out["sensitivity"] = sensitivity(c, cases)
    n = int(c.study["seeds_per_direction"])
    out["direction"] = direction_seeds(c, cases) if n >= 2 else None
    Path(out_json).parent.mkdir(parents=True, exist_ok=True)
    Path(out_json).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    figure_lambda_study(out, out_figure)


_PARAMS = (
    Param("runs", dict, "runs"),
    Param("survey", dict, "survey"),
    Param("simulation", dict, "simulation"),
    Param("condition", dict, "condition"),
    Param("wheel_radius_m", float, "ingest.wheel_radius_m"),
    Param("navigate", dict, "navigate"),
    Param("lambda_study", dict, "lambda_study"),
)

STAGES = (
    Stage(
        name="lambda-study-case",
        help="one case of the λ study: its runs re-simulated, each run's XTE RMS over the λ grid",
        outputs=(Arg("--out"),),
        options=(Arg("--case", help=case_ids_hint()),),
        params=_PARAMS,
        call=lambda a, p: lambda_study_case(p, a.case, a.out),
    ),
    Stage(
        name="lambda-study",
        help="λ* with each simulated effect off, parameter sensitivity, cw/ccw seeds",
        inputs=(Arg("--case-result", many="append", required=False, metavar="JSON"),),
        outputs=(Arg("--out-json"), Arg("--out-figure")),
        params=_PARAMS,
        call=lambda a, p: lambda_study(p, a.out_json, a.out_figure, a.case_result or None),
    ),
)
