"""Stage ``sweep``: one job per run evaluates the whole parameter space, scored, as a tidy table.

Axes: the λ grid of the pendulum model (one compiled pass, :func:`pipeline.core.sweep.sweep_lambda`),
every configured roll model and algorithm at the configured settings, and a list of low-pass
cutoffs (the run is re-conditioned for each). Rows: run, direction, algorithm, roll model, λ,
cutoff and every metric.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import lambda_grid, survey_from_config
from pipeline.core.calibration import (
    apply_calibration,
    calibrated_navigate,
    in_spans,
    overlaps_spans,
)
from pipeline.core.metrics import METRIC_KEYS, distance_travelled, first_lap_index, xte_scores
from pipeline.core.roll import FUSED_ROLL_MODELS
from pipeline.io.tables import SCHEMAS, SWEEP_SCHEMA, read_columns, write_sweep_table
from pipeline.progress import Progress
from pipeline.stages.condition import condition_signals
from pipeline.stages.navigate import (
    applied_calibration,
    from_start,
    initial_pose,
    navigate_variant,
    variants,
)
from pipeline.stages.registry import RUN_PARAMS, Arg, Param, Stage

METRICS = (*METRIC_KEYS, "on_road_first_lap")
#: Scores against the reference trajectory (NaN where the run has none), per λ and variant.
REFERENCE_METRICS = (
    "position_error_mean_m",
    "position_error_rms_m",
    "position_error_final_m",
    "outage_p95_m",
)
#: What the sweep uses of the reference: its track (the position errors, and the conditioning's
#: reference aid: rest detection, the speed check).
_REFERENCE_TRACK = ("t_ns", "x_m", "y_m")


def _reference_scores(
    nav_t: np.ndarray,
    x: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    ref: dict,
    score: dict,
    spans: Sequence[Sequence[int]] = (),
) -> dict[str, float]:
    """Mean, RMS and final position error against the reference, in the score stage's window
    and alignment (:func:`pipeline.stages.score.score_window`, :func:`ate`); path samples in
    ``spans`` (what the calibration used) are left out, as the score stage leaves them out."""
    from pipeline.core.trajectory_metrics import ate
    from pipeline.stages.score import score_window

    nan = dict.fromkeys(REFERENCE_METRICS[:3], float("nan"))  # outage_p95_m: _Sweep.outage_p95
    if not ref["t_ns"].size:
        return nan
    cols = {"t_ns": nav_t, "x_m": x, "y_m": y, "speed_mps": u}
    if len(spans):
        keep = ~in_spans(nav_t, spans)
        cols = {k: v[keep] for k, v in cols.items()}
        if cols["t_ns"].size < 2:
            return nan
    c = score_window(cols, score.get("window") or {})
    try:
        a = ate(
            c["t_ns"],
            np.column_stack([c["x_m"], c["y_m"]]),
            ref["t_ns"],
            np.column_stack([ref["x_m"], ref["y_m"]]),
            alignment=score["alignment"],
            align_seconds=score["align_seconds"],
        )
    except ValueError:
        return nan
    return {
        "position_error_mean_m": a["mean_m"],
        "position_error_rms_m": a["rmse_m"],
        "position_error_final_m": a["final_m"],
    }


@dataclass
class _Sweep:
    """One run's sweep: what every row needs (run, start pose, survey, reference, scoring)
    and the table's columns, filled row block by row block."""

    run_id: str
    run: dict[str, Any]
    navigate: dict[str, Any]
    survey: Any
    ref: dict[str, np.ndarray]
    score: dict[str, Any]
    pose0: Any
    wt: dict[str, np.ndarray]
    cols: dict[str, list] = field(default_factory=lambda: {k: [] for k in SWEEP_SCHEMA.names})
    #: The outage windows of sweep.objective outage (issue #27), built on the first path.
    outages: dict[str, Any] | None = None
    #: [start, stop] ns spans the run's calibration fitted on: never scored (issue #27).
    spans: list[list[int]] = field(default_factory=list)
    _windows: Any = None

    def add(
        self,
        algo: str,
        model: str,
        lam: np.ndarray,
        cutoff: float,
        duration: float,
        m: dict,
        crossover: float = float("nan"),
    ) -> None:
        """Rows for each λ of ``lam`` with the metrics ``m`` (arrays over λ, or scalars)."""
        cols, k = self.cols, lam.size
        cols["crossover_hz"] += [float(crossover)] * k
        cols["run"] += [self.run_id] * k
        cols["direction"] += [self.run["direction"]] * k
        cols["algorithm"] += [algo] * k
        cols["roll_model"] += [model] * k
        cols["lambda"] += lam.tolist()
        cols["cutoff_hz"] += [float(cutoff)] * k
        cols["duration_s"] += [duration] * k
        for key in (*METRICS, *REFERENCE_METRICS):
            v = m.get(key, np.nan if key != "on_road_first_lap" else False)
            cols[key] += np.broadcast_to(np.atleast_1d(v), (k,)).tolist()

    def scores(self, nav: Any) -> dict[str, Any]:
        """Survey and reference scores of one single-λ path."""
        sc: dict[str, Any] = {}
        survey = self.survey
        if survey is not None:
            d = distance_travelled(nav.t_ns, nav.u)
            xte = survey.cross_track_error(nav.x, nav.y, self.run["direction"])
            sc = xte_scores(
                nav.t_ns, xte, d, survey.half_width_m, first_lap_index(d, survey.perimeter_m)
            )
        sc.update(
            _reference_scores(nav.t_ns, nav.x, nav.y, nav.u, self.ref, self.score, self.spans)
        )
        sc["outage_p95_m"] = self.outage_p95(nav)
        return sc

    def outage_p95(self, nav: Any) -> float:
        """p95 end error of outages of ``outages.objective_length_s`` (NaN without them)."""
        if self.outages is None or self.ref["t_ns"].size < 10 or nav.t_ns.size < 2:
            return float("nan")
        from pipeline.stages.outages import p95_end_error, reference_windows

        if self._windows is None or self._windows[0] != (int(nav.t_ns[0]), int(nav.t_ns[-1])):
            rw = reference_windows(
                nav.t_ns, self.ref, self.outages, [self.outages["objective_length_s"]]
            )
            if self.spans:  # an outage over calibration samples is not scored (stage outages)
                rw.valid &= ~overlaps_spans(rw.win.t_start_ns, rw.win.t_end_ns, self.spans)
            self._windows = ((int(nav.t_ns[0]), int(nav.t_ns[-1])), rw)
        return p95_end_error(nav.t_ns, nav.x, nav.y, nav.psi, self._windows[1])

    def pendulum_lambdas(
        self, sig: dict[str, np.ndarray], lambdas: np.ndarray, max_roll: float
    ) -> dict[str, np.ndarray]:
        """Basic with the pendulum roll (eq. 2) over the λ grid: the survey metrics in one
        compiled pass, the reference scores one path per λ (each freed on return)."""
        from pipeline.core.navigate import navigate_basic

        t, u, w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
        survey = self.survey
        if survey is not None:
            dist = distance_travelled(t, u)
            lap = first_lap_index(dist, survey.perimeter_m)
            # The block's closed-form distance or a surveyed polyline's (through a grid): exact.
            from pipeline.core.sweep import sweep_lambda

            m = sweep_lambda(
                t,
                u,
                w,
                self.pose0,
                lambdas,
                survey,
                self.run["direction"],
                dist,
                lap,
                max_roll=max_roll,
            )
            del dist
        else:
            m = {key: np.full(lambdas.size, np.nan) for key in METRIC_KEYS}
            m["on_road_first_lap"] = np.zeros(lambdas.size, bool)
        if self.ref["t_ns"].size:
            per = []
            for lam in lambdas:
                nav = navigate_basic(t, u, w, self.pose0, lam=float(lam), max_roll=max_roll)
                sc = _reference_scores(t, nav.x, nav.y, nav.u, self.ref, self.score, self.spans)
                per.append(sc | {"outage_p95_m": self.outage_p95(nav)})
                del nav
            for key in REFERENCE_METRICS:
                m[key] = np.array([p[key] for p in per])
        return m

    def fused_path_scores(
        self, sig: dict[str, np.ndarray], model: str, fc: float, lam: float, max_roll: float
    ) -> dict[str, Any]:
        """Scores of Basic with a fused roll (pendulum + roll gyro) at one (λ, crossover); the
        path is scored and dropped before the next one is computed."""
        from pipeline.core.navigate import navigate_basic

        rp = {**self.navigate["roll_params"].get(model, {}), "crossover_hz": float(fc)}
        nav = navigate_basic(
            sig["t_ns"],
            sig["speed_mps"],
            sig["gyro_z"],
            self.pose0,
            lam=float(lam),
            max_roll=max_roll,
            roll=model,
            roll_params=rp,
            roll_rate=sig["gyro_x"],
        )
        return self.scores(nav)

    def variant_row(self, name: str, sig: dict[str, np.ndarray]) -> tuple | None:
        """(algorithm, roll model, λ, scores, crossover) of one other variant; None where it
        does not run (the navigate stage reports why: skipped_variants in metrics.json). Its
        path is freed on return, before the next variant's is computed."""
        try:
            nav = navigate_variant(name, sig, self.pose0, self.navigate, self.wt)
        except ValueError:
            return None
        algo, _, model = name.partition("-")
        model = model or nav.info.get("roll_model", "none")
        lam = (
            np.array([nav.info["lambda"]])
            if np.isfinite(nav.info.get("lambda", np.nan))
            else np.array([np.nan])
        )
        return algo, model, lam, self.scores(nav), nav.info.get("crossover_hz", float("nan"))


def _fused_rows(
    sw: _Sweep,
    sig: dict[str, np.ndarray],
    fused: list[str],
    crossovers: list[float],
    lambdas: np.ndarray,
    cutoff: float,
    duration: float,
    max_roll: float,
    progress: Progress,
) -> None:
    """The fused roll's crossover beside λ (its pendulum uses λ): one path per pair."""
    for model in fused:
        for fc in crossovers:
            for lam in lambdas:
                sc = sw.fused_path_scores(sig, model, fc, lam, max_roll)
                sw.add("basic", model, np.array([lam]), cutoff, duration, sc, fc)
                progress.update()


def _conditioned(
    sw: _Sweep,
    tables: dict[str, str | Path],
    spd: dict[str, np.ndarray],
    cond: dict[str, Any],
    wheel_radius_m: float,
    survey_cfg: dict[str, Any],
    t_start: int | None,
    cal: dict[str, Any] | None,
) -> dict[str, np.ndarray]:
    """The run conditioned at one cutoff, from the path's start, calibrated as navigate's.

    Under ``initial_pose: reference`` the start is the navigate stage's (the first motion, its
    heading carried back by this cutoff's yaw gyro), and ``sw.pose0`` is set to it, so the sweep
    scores the path that stage writes."""
    ref = sw.ref
    sig, _ = condition_signals(
        read_columns(tables["imu"], "imu", SCHEMAS["imu"].names)[0],
        spd,
        sw.wt,
        cond,
        wheel_radius_m,
        ref if cond.get("use_reference") and ref["t_ns"].size >= 2 else None,
    )
    if sw.navigate["initial_pose"] == "reference":
        sw.pose0, t_start = initial_pose(
            "reference", sw.run, survey_cfg, tables["reference"], sw.navigate, sig
        )
    sig = from_start(sig, t_start)
    if cal:
        sig["speed_mps"], sig["gyro_z"] = apply_calibration(sig["speed_mps"], sig["gyro_z"], cal)
    return sig


def sweep_run(
    tables: dict[str, str | Path],
    out_path: str | Path,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    navigate: dict[str, Any],
    sweep: dict[str, Any],
    condition: dict[str, Any],
    wheel_radius_m: float,
    score: dict[str, Any] | None = None,
    outages: dict[str, Any] | None = None,
    calibration_path: str | Path | None = None,
) -> None:
    """``tables``: paths of the run's ``imu``, ``speed``, ``wheel_ticks`` and ``reference`` tables.

    With ``calibration_path`` (stage calibrate's JSON, issue #27) every path is navigated on the
    calibrated speed and yaw gyro, as the navigate stage's, and the samples the calibration used
    are left out of every reference score: the sweep's best λ is not graded on its own homework.

    Survey metrics (the compiled pass) where the run has a survey; reference metrics (position
    error, per λ by :func:`navigate_basic`) where it has a reference; NaN columns otherwise.
    Per low-pass cutoff: Basic over the λ grid, each fused roll over (λ, crossover), then the
    other variants at their configured settings.
    """
    # Batch-wise reads of what is used. The IMU table (the largest) is read again per cutoff
    # and dropped once conditioned, so it is not held beside the paths.
    spd, _ = read_columns(tables["speed"], "speed", SCHEMAS["speed"].names)
    wt, _ = read_columns(tables["wheel_ticks"], "wheel_ticks", SCHEMAS["wheel_ticks"].names)
    ref, _ = read_columns(tables["reference"], "reference", _REFERENCE_TRACK)
    pose0, t_start = initial_pose(
        navigate["initial_pose"], run, survey_cfg, tables["reference"], navigate
    )
    cal = applied_calibration(calibration_path)
    # The variants outside the swept grids run at the calibrated λ and crossovers, as navigate's.
    navigate = calibrated_navigate(navigate, cal)
    sw = _Sweep(
        run_id,
        run,
        navigate,
        survey_from_config(survey_cfg),
        ref,
        score or {"window": {}, "alignment": "none", "align_seconds": None},
        pose0,
        wt,
        outages=outages if sweep.get("objective") == "outage" else None,
    )
    sw.spans = list((cal or {}).get("calibration_spans_ns") or [])
    lambdas = lambda_grid(sweep["lambda"])
    cutoffs = sweep["cutoff_hz"] or [condition["lowpass"]["cutoff_hz"]]
    others = [
        v
        for v in variants({**navigate, "algorithms": sweep["algorithms"] or navigate["algorithms"]})
        if v != "basic"
    ]
    fused = [mm for mm in navigate["roll_models"] if mm in FUSED_ROLL_MODELS]
    crossovers = sweep.get("fused_crossover_hz") or [0.1]
    max_roll = np.deg2rad(navigate["max_roll_deg"])
    # Steps: per cutoff, the λ block, one per fused (model, crossover, λ), and the other variants.
    progress = Progress(
        f"sweep {run_id}", len(cutoffs) * (2 + len(fused) * len(crossovers) * lambdas.size)
    )
    for cutoff in cutoffs:
        cond = {**condition, "lowpass": {**condition["lowpass"], "cutoff_hz": float(cutoff)}}
        sig = _conditioned(sw, tables, spd, cond, wheel_radius_m, survey_cfg, t_start, cal)
        duration = (int(sig["t_ns"][-1]) - int(sig["t_ns"][0])) * 1e-9
        sw.add(
            "basic",
            "pendulum",
            lambdas,
            cutoff,
            duration,
            sw.pendulum_lambdas(sig, lambdas, max_roll),
        )
        progress.update()
        _fused_rows(sw, sig, fused, crossovers, lambdas, cutoff, duration, max_roll, progress)
        for name in others:
            row = sw.variant_row(name, sig)
            if row is not None:
                sw.add(*row[:3], cutoff, duration, *row[3:])
        del sig
        progress.update()
    progress.done()
    meta = {
        "table": "sweep",
        # Under the se2 policy the sweep still starts every path at the surveyed pose, unaligned.
        "initial_pose_policy": "survey"
        if navigate["initial_pose"] == "se2"
        else navigate["initial_pose"],
        "lambda_grid": sweep["lambda"],
    }
    write_sweep_table(sw.cols, out_path, meta)


STAGES = (
    Stage(
        name="sweep",
        help="the λ grid, roll models, algorithms and cutoffs of one run, scored",
        inputs=(
            Arg("--imu"),
            Arg("--speed"),
            Arg("--wheel-ticks"),
            Arg("--reference"),
            Arg("--calibration", required=False, help="stage calibrate's JSON, applied"),
        ),
        outputs=(Arg("--out"),),
        params=(
            *RUN_PARAMS,
            Param("sweep", dict, "sweep"),
            Param("condition", dict, "condition"),
            Param("wheel_radius_m", float, "ingest.wheel_radius_m"),
            Param("score", dict, "score"),
            Param("outages", dict, "outages"),
        ),
        call=lambda a, p: sweep_run(
            {
                "imu": a.imu,
                "speed": a.speed,
                "wheel_ticks": a.wheel_ticks,
                "reference": a.reference,
            },
            a.out,
            p["run_id"],
            p["run"],
            p["survey"],
            p["navigate"],
            p["sweep"],
            p["condition"],
            p["wheel_radius_m"],
            p.get("score"),
            p.get("outages"),
            a.calibration,
        ),
    ),
)
