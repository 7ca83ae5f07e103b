"""Stage ``calibrate``: fit a run's speed scale, yaw gyro and λ on the reference, never on what is scored.

Config section ``calibration`` (``config/schema.yaml``): ``fit`` lists what to fit
(``speed_scale``, ``gyro_bias``, ``gyro_scale``, ``lambda``, ``fused_crossover``; empty: the
stage is not run);
``split`` says on what:

* ``window``: the run's first ``seconds`` of motion; its scores use only what follows;
* ``blocks``: alternating ``block_s`` blocks of the run; its scores use the others;
* ``other_runs``: the other runs of the same vehicle (``runs.<run>.vehicle``), leave-one-run-out;
  all of this run is scored. A vehicle with no other run falls back to ``window`` and says so.

The fits and their ± are in :mod:`pipeline.core.calibration`; this stage reads the conditioned
signals and the reference, puts the reference's ground speed and course rate on the IMU
clock, and writes ``results/<run>/calibration.json``: every value with its ±, its source runs
and samples, and the split, so the score stages know which samples they may use.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.calibration import (
    CROSSOVER_SUFFIX,
    NO_CORRECTION,
    SIGNIFICANT_SIGMAS,
    Fit,
    apply_calibration,
    block_labels,
    calibrated_navigate,
    fit_crossover,
    fit_lambda,
    fit_speed_scale,
    fit_yaw_gyro,
    significant,
    split_masks,
)
from pipeline.core.conditioning import sample_rate_hz
from pipeline.core.motion import STRAIGHT_MAX_ACCEL_MPS2, reference_velocity, stretches_of
from pipeline.core.roll import FUSED_ROLL_MODELS, roll_fused
from pipeline.frames import G
from pipeline.io.tables import read_columns, read_table
from pipeline.stages.registry import RUN_PARAMS, Arg, Param, Stage

#: The course rate is a central difference over this window [s] of the reference's positions
#: (``reference_velocity``); the gyro and speed are averaged over the same window so the fits
#: compare like with like (a 1 s box average of ω against the course's 1 s chord).
WINDOW_S = 1.0


def _window_samples(t_ns: np.ndarray) -> int:
    """Samples in :data:`WINDOW_S` at the signals' rate (at least 1)."""
    return max(round(WINDOW_S * sample_rate_hz(t_ns)), 1)


def _box(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` samples (edges averaged over what exists)."""
    if n <= 1:
        return np.asarray(x, np.float64)
    k = np.ones(n)
    num = np.convolve(np.nan_to_num(x), k, mode="same")
    den = np.convolve(np.ones(len(x)), k, mode="same")
    return num / den


def reference_on_imu(sig: dict[str, np.ndarray], ref: dict[str, np.ndarray], min_speed: float):
    """Reference ground speed, course rate and validity on the signals' clock, with the speed and
    yaw gyro averaged over the same window; and the samples where both move."""
    t = sig["t_ns"]
    if ref["t_ns"].size < 10 or t.size < 10:
        z = np.zeros(t.size)
        return z, z, z, z, np.zeros(t.size, bool)
    v, course, ok = reference_velocity(ref["t_ns"], ref["x_m"], ref["y_m"], t, WINDOW_S)
    rate = np.gradient(np.unwrap(course), t.astype(np.float64) * 1e-9)
    n = _window_samples(t)
    u, w = _box(sig["speed_mps"], n), _box(sig["gyro_z"], n)
    # Steady speed only: where the speed changes, a clock offset between the speed log and the
    # reference of a few tens of ms (or the reference's own lag) biases the ratio V/u by
    # (du/dt)·δt/u, and a ride's starts outnumber its stops in the first seconds of motion.
    accel = np.gradient(u, t.astype(np.float64) * 1e-9)
    steady = np.abs(accel) < STRAIGHT_MAX_ACCEL_MPS2
    both = ok & (v > min_speed) & (sig["speed_mps"] > 1.0) & np.isfinite(rate) & steady
    return v, rate, u, w, both


def _fit_dict(f: Fit | None, source: str, unit: str, key: str = "") -> dict[str, Any] | None:
    if f is None:
        return None
    d = {
        "value": f.value,
        "sigma": f.sigma,
        "unit": unit,
        "samples": f.samples,
        "blocks": f.blocks,
        "source": source,
        "applied": True,
    }
    if f.at_edge:
        d["applied"] = False
        d["at_grid_edge"] = True
        d["reason"] = (
            "the least cost is at the edge of the fitted grid: the best value may lie outside "
            "it, so this is a bound, not an estimate (widen the grid: sweep.lambda, "
            "sweep.fused_crossover_hz)"
        )
    elif key in NO_CORRECTION and not significant(d, NO_CORRECTION[key]):
        d["applied"] = False
        d["reason"] = (
            f"within {SIGNIFICANT_SIGMAS:g}σ of no correction ({NO_CORRECTION[key]:g}): "
            "not told apart from its own noise, which applying it would add"
        )
    return d


def _load(sig_path: str, ref_path: str) -> tuple[dict, dict]:
    sig, _ = read_columns(sig_path, "signals", ["t_ns", "speed_mps", "gyro_z", "gyro_x"])
    ref, _ = read_table(ref_path, "reference")
    return sig, ref


def _calibration_samples(
    run_id: str, tables: dict[str, tuple[str, str]], cal: dict[str, Any], vehicle_runs: list[str]
) -> tuple[dict[str, Any], list[str], str, str | None]:
    """The calibration samples stacked (reference speed and course rate, averaged u and ω,
    jackknife labels), the runs they come from, the split used and a fallback note."""
    split = cal["split"]
    others = [r for r in vehicle_runs if r != run_id and r in tables]
    note = None
    if split == "other_runs" and not others:
        note = (
            f"split other_runs: run {run_id} has no other run of its vehicle; fell back to "
            f"window (its first {cal['seconds']:g} s of motion)"
        )
        split = "window"
    sources = others if split == "other_runs" else [run_id]
    cols: dict[str, list] = {k: [] for k in ("v", "rate", "u", "w", "labels")}
    first = 0
    spans: list[list[int]] = []
    # Each source's signals and calibration samples, for the fits that need a whole series (a
    # fused roll is a zero-phase filter over the run, not a function of one sample).
    series: list[tuple[dict[str, np.ndarray], np.ndarray]] = []
    for rid in sources:
        sig, ref = _load(*tables[rid])
        v, rate, u, w, both = reference_on_imu(sig, ref, cal["min_speed_mps"])
        if rid == run_id:
            own = split_masks(sig["t_ns"], both, split, cal["seconds"], cal["block_s"])[0]
            both &= own
            t = sig["t_ns"]
            spans = [[int(t[a]), int(t[b - 1])] for a, b in stretches_of(own, t, 0.0)]
        lab = block_labels(sig["t_ns"], both, cal["jackknife_block_s"], first)
        first = int(lab.max()) + 1 if (lab >= 0).any() else first
        series.append((sig, both))
        for k, x in zip(cols, (v, rate, u, w, lab), strict=True):
            cols[k].append(x)
    stacked = {k: np.concatenate(x) if x else np.zeros(0) for k, x in cols.items()}
    stacked["labels"] = stacked["labels"].astype(np.int64)
    stacked["spans"] = spans
    stacked["series"] = series
    return stacked, sources, split, note


#: The crossover fit's range [Hz], widened to hold ``sweep.fused_crossover_hz`` where that goes
#: further: from where the roll-rate gyro's bias drift takes over (0.01 Hz) to above the
#: rider's weave (2 Hz). On the development e-bike logs the fit lands at 0.46-0.69 Hz, beyond
#: the sweep's default 0.2 Hz: a fit over the sweep's grid only would sit on its edge.
CROSSOVER_RANGE_HZ = (0.01, 2.0)
#: Ratio of neighbouring crossovers on the fit's grid: the yaw-rate cost is not a parabola in
#: log f over a factor of 1.7 (0.03 to 0.05: a fit 15 % off on a noise-free case), over 1.1 it is.
CROSSOVER_GRID_RATIO = 1.1


def crossover_grid(sweep_fc: list[float] | None) -> np.ndarray:
    """The crossovers the fit tries: log-spaced at :data:`CROSSOVER_GRID_RATIO` over
    :data:`CROSSOVER_RANGE_HZ`, widened to the sweep's smallest and largest crossover."""
    fc = [float(f) for f in (sweep_fc or [])]
    lo = min([CROSSOVER_RANGE_HZ[0], *fc])
    hi = max([CROSSOVER_RANGE_HZ[1], *fc])
    n = int(np.ceil(np.log(hi / lo) / np.log(CROSSOVER_GRID_RATIO))) + 1
    return np.geomspace(lo, hi, n)


def fused_models(navigate: dict[str, Any]) -> list[str]:
    """The fused roll models the run uses (navigate.roll_models), whose crossover is fitted."""
    return [m for m in FUSED_ROLL_MODELS if m in navigate.get("roll_models", [])]


def _fit_crossover(
    s: dict[str, Any],
    fits: dict[str, Any],
    model: str,
    lam: float,
    navigate: dict[str, Any],
    grid: np.ndarray,
) -> Fit | None:
    """The crossover of ``model`` on the calibration samples: per source run and grid value, the
    fused roll over the whole run (calibrated speed and gyro, λ as fitted), its yaw rate ω/cos φ
    (eq. 3) averaged over the course rate's window, compared at the calibration samples."""
    max_roll = np.deg2rad(navigate["max_roll_deg"])
    base = navigate["roll_params"].get(model, {})
    # Crossovers below every source's Nyquist frequency only (the filter refuses the others).
    rates_hz = [sample_rate_hz(sig["t_ns"]) for sig, _ in s["series"] if sig["t_ns"].size >= 10]
    grid = grid[grid < 0.45 * min(rates_hz, default=np.inf)]
    if grid.size < 3:
        return None
    rates = []
    for sig, both in s["series"]:
        t = sig["t_ns"]
        u, w = apply_calibration(sig["speed_mps"], sig["gyro_z"], fits)
        if t.size < 10:
            rates.append(np.zeros((grid.size, int(both.sum()))))
            continue
        n = _window_samples(t)
        per = []
        for fc in grid:
            prm = {**base, "lam": lam, "crossover_hz": float(fc)}
            phi, _ = roll_fused(model, t, u, w, sig["gyro_x"], prm, max_roll=max_roll)
            per.append(_box(w / np.cos(phi), n)[both])
        rates.append(np.array(per))
    # ``both`` of each source is where its labels are set, in the stacked order.
    on = s["labels"] >= 0
    yaw = np.concatenate(rates, axis=1)
    return fit_crossover(yaw, s["rate"][on], s["labels"][on], grid)


def calibrate(
    run_id: str,
    tables: dict[str, tuple[str, str]],
    cal: dict[str, Any],
    navigate: dict[str, Any],
    vehicle_runs: list[str],
    lambda_grid: np.ndarray,
    sweep_fc: list[float] | None = None,
) -> dict[str, Any]:
    """The calibration of ``run_id`` (see the module's docstring); ``tables`` maps each run to
    its (signals, reference) paths."""
    s, sources, split, note = _calibration_samples(run_id, tables, cal, vehicle_runs)
    lab = s["labels"]
    src = f"{split}: " + ", ".join(sources)
    out: dict[str, Any] = {
        "run": run_id,
        "fit": list(cal["fit"]),
        "split": split,
        "split_requested": cal["split"],
        "source_runs": sources,
        "calibration_samples": int((lab >= 0).sum()),
        # This run's own stamps the calibration may use: no score may use them.
        "calibration_spans_ns": s["spans"],
        "window_s": cal["seconds"] if split == "window" else None,
        "block_s": cal["block_s"] if split == "blocks" else None,
        "sigma": "delete-one-block jackknife over blocks of "
        f"{cal['jackknife_block_s']:g} s of calibration samples",
    }
    if note:
        out["note"] = note
    if (lab >= 0).sum() < 20:
        out["applied"] = False
        out["reason"] = (
            f"fewer than 20 calibration samples where the reference and the speed both move "
            f"(reference faster than {cal['min_speed_mps']:g} m/s) in {src}"
        )
        return out
    fits: dict[str, Any] = {}
    refused = {}
    fit = list(cal["fit"])
    if split == "other_runs" and "gyro_bias" in fit:
        # A gyro's bias changes at every power-on and drifts with temperature: another run's
        # residual bias is not this run's (the development logs: 0.001-0.003 rad/s apart).
        fit.remove("gyro_bias")
        refused["gyro_bias_rad_s"] = (
            "not fitted on other runs: a gyro's bias changes at every power-on; use split "
            "window or blocks to fit it on the run itself"
        )
    if "speed_scale" in fit:
        fits["speed_scale"] = _fit_dict(
            fit_speed_scale(s["v"], s["u"], lab), src, "-", "speed_scale"
        )
    u, w = apply_calibration(s["u"], s["w"], fits)
    if "gyro_bias" in fit or "gyro_scale" in fit:
        roll = np.arcsin(np.clip(navigate["lambda"] * u * w / G, -0.9, 0.9))  # eq. 2
        k, b = fit_yaw_gyro(w, s["rate"], roll, lab, "gyro_scale" in fit)
        if "gyro_scale" in fit:
            fits["gyro_scale"] = _fit_dict(k, src, "-", "gyro_scale")
        if "gyro_bias" in fit:
            fits["gyro_bias_rad_s"] = _fit_dict(b, src, "rad/s", "gyro_bias_rad_s")
        u, w = apply_calibration(u, w, {k2: v for k2, v in fits.items() if k2 != "speed_scale"})
    if "lambda" in fit:
        lam = fit_lambda(u, w, s["rate"], lab, lambda_grid, np.deg2rad(navigate["max_roll_deg"]))
        fits["lambda"] = _fit_dict(lam, src, "-")
    if "fused_crossover" in fit:
        lam = calibrated_navigate(navigate, {"applied": True, **fits})["lambda"]
        for model in fused_models(navigate):
            f = _fit_crossover(s, fits, model, lam, navigate, crossover_grid(sweep_fc))
            fits[model + CROSSOVER_SUFFIX] = _fit_dict(f, src, "Hz")
    out["applied"] = True
    out |= {k: v for k, v in fits.items() if v is not None}
    out["not_fitted"] = sorted(k for k, v in fits.items() if v is None) + sorted(refused)
    if refused:
        out["refused"] = refused
    return out


def calibrate_run(
    run_tables: list[str], out_json: str | Path, run_id: str, runs: dict, params: dict
) -> None:
    """``run_tables``: ``RUN:SIGNALS:REFERENCE`` items, this run's and its vehicle's others."""
    tables = {}
    for item in run_tables:
        rid, sig, ref = item.split(":")
        tables[rid] = (sig, ref)
    vehicle = runs[run_id].get("vehicle")
    vehicle_runs = [r for r in runs if runs[r].get("vehicle") == vehicle] if vehicle else [run_id]
    lg = params["sweep_lambda"]
    grid = np.round(np.arange(lg["start"], lg["stop"] + 1e-9, lg["step"]), 10)
    res = calibrate(
        run_id,
        tables,
        params["calibration"],
        params["navigate"],
        vehicle_runs,
        grid,
        params.get("sweep_crossovers"),
    )
    Path(out_json).write_text(json.dumps(res, indent=1, sort_keys=True) + "\n")


STAGES = (
    Stage(
        name="calibrate",
        help="fit speed scale, yaw gyro and λ on the reference (split from what is scored)",
        inputs=(Arg("--run-tables", many="append", metavar="RUN:SIGNALS:REFERENCE"),),
        outputs=(Arg("--out"),),
        params=(
            *RUN_PARAMS,
            Param("runs", dict, "runs"),
            Param("calibration", dict, "calibration"),
            Param("sweep_lambda", dict, "sweep.lambda"),
            Param("sweep_crossovers", list, "sweep.fused_crossover_hz"),
        ),
        call=lambda a, p: calibrate_run(a.run_tables, a.out, p["run_id"], p["runs"], p),
    ),
)
