"""Do the ± that motonav prints hold? A Monte-Carlo check on simulated field logs (issue #26).

Every case is one short simulated ride (:mod:`pipeline.field_log`) with its own drawn truths:
route (one-way block laps either way, or two-way: a figure of eight, a weave), the simulator's
own machine and sensor draws (a seed of its own), a mounting (upright at a few degrees, a phone
lying flat at any yaw, or upright in a bar holder), a side-stand lean at the rests, the speed's
and the GNSS's clock offsets (0-1.5 s), a 1 or 10 Hz GNSS with metres of slow error, a speed
scale, and a logger that may start and stop while moving (no rest). The estimators then run in
memory exactly as ``motonav init`` runs them on a real log: ingest's mounting
(:func:`pipeline.stages.alignment.estimate_mounting`, the up-axis check), its clock offsets
(:func:`pipeline.stages.alignment.estimate_clock_offsets`), then the condition stage
(:func:`pipeline.stages.condition.condition_signals` with init's ``condition`` choices: bias
``auto``, the GNSS as reference).

For each estimate that carries a ± the table gives the cases it was produced in (with a ±), the
cases it was refused or had no ± (counted, with the reasons), the coverage (the truth within 2σ:
85-99 % asked), the mean error and the median σ (|mean error| < median σ / 2 asked). Same
``cases`` and ``seed``: the same table.
"""

from __future__ import annotations

import copy
import re
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.field_log import FieldLog, FieldLogDraws, field_log, gyro_bias_in_channel
from pipeline.frames import FLU_TO_FRD

#: (name, unit, scale from the estimator's unit to the table's)
ESTIMATES = (
    ("mounting_roll_deg", "deg", 1.0),
    ("mounting_pitch_deg", "deg", 1.0),
    ("mounting_yaw_deg", "deg", 1.0),
    ("speed_offset_s", "ms", 1e3),
    ("reference_offset_s", "ms", 1e3),
    ("gyro_bias_rest_rad_s", "mrad/s", 1e3),
    ("gyro_bias_motion_rad_s", "mrad/s", 1e3),
    ("speed_scale", "%", 1e2),
)
COVERAGE_RANGE = (0.85, 0.99)


@dataclass(frozen=True)
class Case:
    """One drawn case: the run's config section, the draws on its log, and a label."""

    run: dict[str, Any]
    draws: FieldLogDraws
    label: str
    #: The simulated machine's sideslip per g [rad]: drawn per case, so the estimators' nominal
    #: value (pipeline.core.motion.SIDESLIP_PER_G_RAD) is never the simulated tyre's exactly.
    sideslip_per_g_rad: float = 0.09


def _route(rng: np.random.Generator, run: dict[str, Any]) -> str:
    """One-way block laps (either way) or a two-way route; about 60-100 s of motion."""
    sp = run["simulate"]
    kind = rng.choice(["block", "block", "figure_eight", "weave"])
    sp["cruise_speed_mps"] = float(rng.uniform(6.5, 10.0))
    sp["route"] = str(kind)
    if kind == "block":
        run["direction"] = str(rng.choice(["cw", "ccw"]))
        sp["laps"] = float(rng.uniform(0.8, 1.2))
        run["start"] = {"along_m": float(rng.uniform(20.0, 80.0))}
        return f"block-{run['direction']}"
    if kind == "figure_eight":
        sp["radius_m"] = float(rng.uniform(20.0, 35.0))
        sp["laps"] = float(rng.uniform(1.0, 1.6))
        return "figure-eight"
    sp["amplitude_m"] = float(rng.uniform(2.0, 6.0))
    sp["wavelength_m"] = float(rng.uniform(60.0, 250.0))
    sp["laps"] = float(sp["cruise_speed_mps"] * rng.uniform(60.0, 90.0) / sp["wavelength_m"])
    return "weave"


def _mounting(rng: np.random.Generator) -> tuple[tuple[float, float, float], str]:
    kind = rng.choice(["bars", "flat", "flat", "holder"])
    if kind == "flat":  # a phone lying flat (in a tank bag, a flat holder) at any yaw
        rpy = (rng.normal(0, 2.0), rng.normal(0, 2.0), rng.uniform(-180.0, 180.0))
    elif kind == "holder":  # upright in a bar holder, screen to the rider: pitched back
        rpy = (rng.normal(0, 3.0), rng.uniform(-85.0, -60.0), rng.normal(0, 5.0))
    else:  # a box on the frame, a few degrees off
        rpy = (rng.uniform(-8.0, 8.0), rng.uniform(-8.0, 8.0), rng.uniform(-15.0, 15.0))
    return (float(rpy[0]), float(rpy[1]), float(rpy[2])), str(kind)


def draw_case(cfg: dict[str, Any], seed: int, i: int) -> Case:
    """Case ``i`` of a check seeded ``seed`` (its own stream: cases do not depend on N)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, i]))
    run = copy.deepcopy(cfg["runs"][next(iter(cfg["runs"]))])
    run["simulate"] = {**run["simulate"], "seed": int(rng.integers(1, 2**31))}
    route = _route(rng, run)
    trim = bool(rng.uniform() < 0.3)
    run["simulate"]["rest_start_s"] = float(rng.uniform(5.0, 10.0))
    run["simulate"]["rest_end_s"] = float(rng.uniform(3.0, 6.0))
    rpy, mount = _mounting(rng)
    lean = float(rng.choice([-1.0, 1.0]) * rng.uniform(8.0, 15.0)) if rng.uniform() < 0.5 else 0.0
    gnss_hz = 1.0 if rng.uniform() < 0.4 else 10.0
    draws = FieldLogDraws(
        mounting_rpy_deg=rpy,
        side_stand_lean_deg=lean,
        speed_offset_s=float(rng.uniform(0.0, 1.5)),
        reference_offset_s=float(rng.uniform(0.0, 1.5)),
        gnss_rate_hz=gnss_hz,
        # A phone's GNSS: metres of error that wander over a minute or two (multipath, the
        # atmosphere), not a white noise (see FieldLogDraws).
        gnss_noise_m=float(rng.uniform(0.3, 1.5)),
        gnss_noise_tau_s=float(rng.uniform(30.0, 120.0)),
        speed_scale=float(rng.uniform(0.95, 1.05)),
        trim_rests=trim,
        seed=int(rng.integers(0, 2**31)),
    )
    label = f"{route}, {mount}, {gnss_hz:g} Hz GNSS" + (", no rest" if trim else "")
    # Tyres differ: a sideslip per g 0.06-0.13 rad about the nominal 0.09 (drawn last, so the
    # draws above are those of the same seed without it).
    sideslip = float(0.09 * np.exp(rng.normal(0.0, 0.2)))
    return Case(run, draws, label, sideslip)


def _ingest_params(cfg: dict[str, Any]) -> tuple[float, float]:
    ing = cfg.get("ingest") or {}
    return float(ing.get("clock_offset_max_s", 3.0)), float(
        ing.get("clock_offset_min_quality", 0.6)
    )


def _condition_params(cfg: dict[str, Any]) -> dict[str, Any]:
    """The ``condition`` section as ``motonav init`` writes it for a log with GNSS."""
    c = copy.deepcopy(cfg["condition"])
    c["use_reference"] = True
    c["bias"] = "auto"
    c["stationary"] = {**c["stationary"], "adaptive_gyro_threshold": True}
    return c


def _reason(text: str) -> str:
    """A refusal's reason with its figures as # (so that the table counts alike reasons
    together), cut at its first clause."""
    text = text.split(", and")[0].split(": the identity")[0].removeprefix("estimate refused: ")
    text = re.sub(r"-?\d+(\.\d+)?", "#", text)
    return text[:80]


def estimate_case(log: FieldLog, cfg: dict[str, Any]) -> dict[str, Any]:
    """The estimators on ``log`` as ingest and condition run them; (estimate, σ) per estimate,
    or a string saying why there is none."""
    from pipeline.stages.alignment import check_up_axis, estimate_clock_offsets, estimate_mounting
    from pipeline.stages.condition import condition_signals

    max_lag, min_q = _ingest_params(cfg)
    im, sp, g = log.imu, log.speed, log.gnss
    ref = {"t_ns": g["t_ns"], "x_m": g["north_m"], "y_m": g["east_m"]}
    out: dict[str, Any] = {}
    rot, mq = estimate_mounting(im["t_ns"], im["accel"], im["gyro"], sp["t_ns"], sp["speed_mps"])
    if rot is not None:
        rot, _ = check_up_axis(
            im["t_ns"], im["gyro"], rot, ref, max_lag_s=max_lag, min_quality=min_q
        )
    r = np.asarray(rot if rot is not None else np.eye(3))
    for ax in ("roll", "pitch", "yaw"):
        key, sk = f"{ax}_deg", f"{ax}_sigma_deg"
        if not mq.get("applied"):
            out[f"mounting_{key}"] = "refused: " + _reason(mq.get("reason", ""))
        elif mq.get(sk) is None:
            out[f"mounting_{key}"] = "no ±: " + (
                "tilt from rest (fallback)"
                if mq.get("fallback") and ax != "yaw"
                else "yaw fitted through turns"
                if "through the turns" in str(mq.get("yaw", ""))
                else "yaw unobservable"
            )
        else:
            out[f"mounting_{key}"] = (mq[key], mq[sk])
    out["_rotation"] = r
    gyro = im["gyro"] @ r.T @ FLU_TO_FRD
    accel = im["accel"] @ r.T @ FLU_TO_FRD
    offs, oq = estimate_clock_offsets(
        {"speed": "estimate", "reference": "estimate"},
        {"t_ns": im["t_ns"], "gyro_z": gyro[:, 2], "accel_x": accel[:, 0]},
        sp,
        ref,
        max_lag_s=max_lag,
        min_quality=min_q,
        forward_known=bool(mq.get("applied")),
    )
    for k in ("speed", "reference"):
        q = oq[k]
        if not q.get("applied"):
            out[f"{k}_offset_s"] = "refused: " + _reason(q.get("reason", ""))
        elif q.get("offset_sigma_s") is None:
            out[f"{k}_offset_s"] = "no ±: " + (
                "through the reference" if "reference's (on" in q["method"] else "too few blocks"
            )
        else:
            out[f"{k}_offset_s"] = (q["offset_s"], q["offset_sigma_s"])
    imu_cols = {"t_ns": im["t_ns"]}
    imu_cols |= {f"gyro_{a}": gyro[:, i] for i, a in enumerate("xyz")}
    imu_cols |= {f"accel_{a}": accel[:, i] for i, a in enumerate("xyz")}
    spd = {"t_ns": sp["t_ns"] + np.int64(offs["speed"]), "speed_mps": sp["speed_mps"]}
    ref_c = {**ref, "t_ns": ref["t_ns"] + np.int64(offs["reference"])}
    try:
        _, summ = condition_signals(imu_cols, spd, None, _condition_params(cfg), 0.32, ref_c)
    except ValueError as e:
        out["gyro_bias_rest_rad_s"] = out["gyro_bias_motion_rad_s"] = "refused: " + _reason(str(e))
        out["speed_scale"] = "refused: condition failed"
        return out
    out |= _bias_entries(summ)
    chk = summ.get("speed_check") or {}
    sc, ss = chk.get("scale_reference_over_speed"), chk.get("scale_sigma")
    out["speed_scale"] = (
        (sc, ss)
        if sc is not None and ss is not None
        else "refused: too little motion beside the reference"
        if sc is None
        else "no ±: no straights (a chord is shorter than the arc)"
        if chk.get("scale_basis") != "straights"
        else "no ±: too few blocks"
    )
    return out


def _bias_entries(summ: dict[str, Any]) -> dict[str, Any]:
    """The yaw-gyro bias as the condition stage got it: from rests or from the motion."""
    method, sig = summ["bias_method"], summ.get("bias_sigma_rad_s")
    rest = method in ("interpolated", "initial")
    if rest:
        b = summ.get("bias_mean_rad_s", summ["gyro_bias_rad_s"][2] if method == "initial" else None)
    else:
        b = summ["gyro_bias_rad_s"][2]
    here = "gyro_bias_rest_rad_s" if rest else "gyro_bias_motion_rad_s"
    there = "gyro_bias_motion_rad_s" if rest else "gyro_bias_rest_rad_s"
    entry = (b, sig) if b is not None and sig is not None else f"no ±: {method}"
    return {here: entry, there: f"not used: {method}"}


def _truth(log: FieldLog, name: str, rot: Any) -> float | None:
    """The truth of estimate ``name``; the gyro bias's in the channel the estimated mounting
    ``rot`` makes (:func:`pipeline.field_log.gyro_bias_in_channel`)."""
    t = log.truth
    if name.startswith("gyro_bias"):
        return gyro_bias_in_channel(log, rot)
    return {
        "mounting_roll_deg": t["mounting_roll_deg"],
        "mounting_pitch_deg": t["mounting_pitch_deg"],
        "mounting_yaw_deg": t["mounting_yaw_deg"],
        "speed_offset_s": t["speed_offset_ns"] * 1e-9,
        "reference_offset_s": t["reference_offset_ns"] * 1e-9,
        "speed_scale": t["speed_scale"],
    }[name]


def run_case(cfg: dict[str, Any], case: Case) -> dict[str, Any]:
    """One case: its log simulated, the estimates, and (error, σ) or the reason per estimate."""
    sim = {**cfg["simulation"], "sideslip_per_g_rad": case.sideslip_per_g_rad}
    log = field_log(case.run, cfg["survey"], sim, case.draws)
    est = estimate_case(log, cfg)
    res: dict[str, Any] = {"label": case.label}
    for name, _, _ in ESTIMATES:
        e, truth = est.get(name, "not produced"), _truth(log, name, est["_rotation"])
        if isinstance(e, str) or truth is None:
            res[name] = e if isinstance(e, str) else "no truth"
            continue
        err = float(e[0]) - float(truth)
        if name == "mounting_yaw_deg":
            err = (err + 180.0) % 360.0 - 180.0
        res[name] = (err, float(e[1]))
    return res


def monte_carlo(
    cfg: dict[str, Any], cases: int, seed: int, progress: Any = None
) -> list[dict[str, Any]]:
    """``cases`` cases of seed ``seed``, run one after the other; their :func:`run_case` results."""
    out = []
    for i in range(cases):
        out.append(run_case(cfg, draw_case(cfg, seed, i)))
        if progress is not None:
            progress(i + 1, cases, out[-1])
    return out


def coverage_table(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per estimate: cases with a ±, without (and why), coverage within 2σ, mean error, median σ
    and whether the two criteria hold."""
    rows = []
    for name, unit, k in ESTIMATES:
        got = [r[name] for r in results if isinstance(r[name], tuple)]
        why = Counter(r[name] for r in results if isinstance(r[name], str))
        row: dict[str, Any] = {"estimate": name, "unit": unit, "n": len(got), "without": why}
        if got:
            err = np.array([g[0] for g in got]) * k
            sig = np.array([g[1] for g in got]) * k
            cov = float(np.mean(np.abs(err) <= 2 * sig))
            row |= {
                "coverage": cov,
                "mean_error": float(err.mean()),
                "median_sigma": float(np.median(sig)),
                "coverage_ok": COVERAGE_RANGE[0] <= cov <= COVERAGE_RANGE[1],
                "bias_ok": abs(float(err.mean())) < 0.5 * float(np.median(sig)),
            }
        rows.append(row)
    return rows


def format_table(rows: list[dict[str, Any]], cases: int, seed: int) -> str:
    """The table as Markdown, with the cases, the seed and the reasons an estimate was missing."""
    lines = [
        "| estimate | unit | cases with ± | within 2σ | mean error | median σ | holds |",
        "|---|---|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        if r["n"] == 0:
            lines.append(f"| {r['estimate']} | {r['unit']} | 0 | – | – | – | no cases |")
            continue
        ok = (
            "yes"
            if r["coverage_ok"] and r["bias_ok"]
            else (
                ("coverage " if not r["coverage_ok"] else "") + ("bias" if not r["bias_ok"] else "")
            ).strip()
            + " fails"
        )
        lines.append(
            f"| {r['estimate']} | {r['unit']} | {r['n']} | {100 * r['coverage']:.0f} % | "
            f"{r['mean_error']:+.3g} | {r['median_sigma']:.3g} | {ok} |"
        )
    lines.append("")
    lines.append(f"{cases} cases, seed {seed}. Without a ± (refused, or no ± given):")
    for r in rows:
        if r["without"]:
            reasons = "; ".join(f"{n}× {w}" for w, n in r["without"].most_common())
            lines.append(f"- {r['estimate']}: {reasons}")
    return "\n".join(lines)
