"""The λ sweep's optima: best λ per run, direction and overall, leave-one-run-out, and the
fused roll's best (λ, crossover). Read by the campaign page (``model.py``) and by
``benchmarks/readme_numbers.py``."""

from __future__ import annotations

from typing import Any

import numpy as np


def best_lambda(sweep: dict[str, list], objective: str = "xte_rms_m") -> list[dict[str, Any]]:
    """Best λ (smallest ``objective``) per run, per direction (mean over its runs) and overall.

    Each row says whether the optimum lies on the grid's edge (then the grid does not contain
    the optimum, and the number is a bound, not a result)."""
    lam = np.array(sweep["lambda"])
    val = np.array(sweep[objective], dtype=float)
    runs = np.array(sweep["run"])
    dirs = np.array(sweep["direction"])
    grid = np.unique(lam)
    rows = []

    def row(scope: str, g: np.ndarray, v: np.ndarray) -> dict[str, Any] | None:
        if not np.isfinite(v).any():
            return None
        i = int(np.nanargmin(v))
        return {
            "scope": scope,
            "best_lambda": float(g[i]),
            "objective": float(v[i]),
            "xte_rms_m": float(v[i]),
            "on_grid_edge": bool(g[i] in (grid.min(), grid.max())),
        }

    for r in dict.fromkeys(sweep["run"]):
        m = runs == r
        if (b := row(f"run {r}", lam[m], val[m])) is not None:
            rows.append(b)
    for label, mask in [
        ("clockwise runs", dirs == "cw"),
        ("counter-clockwise runs", dirs == "ccw"),
        ("all runs", np.ones_like(dirs, bool)),
    ]:
        if not mask.any():
            continue
        mean = np.array([np.nanmean(val[mask & (lam == g)]) for g in grid])
        if (b := row(label, grid, mean)) is not None:
            rows.append(b)
    return rows


def best_lambda_cv(sweep: dict[str, list], objective: str) -> list[dict[str, Any]]:
    """Leave-one-run-out: the λ best on the other runs (mean objective), scored on the held-out
    run beside that run's own best, so the campaign's λ is not judged on the run it was fitted to."""
    lam = np.array(sweep["lambda"])
    val = np.array(sweep[objective], dtype=float)
    runs = np.array(sweep["run"])
    grid = np.unique(lam)
    ids = list(dict.fromkeys(sweep["run"]))
    out = []
    if len(ids) < 2:
        return out
    for r in ids:
        other = runs != r
        mean = np.array([np.nanmean(val[other & (lam == g)]) for g in grid])
        if not np.isfinite(mean).any():
            continue
        g = grid[int(np.nanargmin(mean))]
        held = val[(runs == r) & (lam == g)]
        own = val[runs == r]
        if not held.size or not np.isfinite(own).any():
            continue
        out.append(
            {
                "held_out": r,
                "lambda_from_others": float(g),
                "objective_held_out": float(held[0]),
                "objective_own_best": float(np.nanmin(own)),
            }
        )
    return out


def sweep_objective(sweep: dict[str, list], wanted: str) -> str:
    """``sweep.objective`` resolved: ``auto`` = xte where the sweep has survey scores."""
    if wanted != "auto":
        return wanted
    xte = np.array(sweep.get("xte_rms_m", []), dtype=float)
    return "xte" if np.isfinite(xte).any() else "position"


def best_pair(sweep: dict[str, list], model: str, key: str) -> tuple[list[dict], dict | None]:
    """Best (λ, crossover) of a fused roll model per run and over all runs (mean objective)."""
    sel = [
        i
        for i, (a, m) in enumerate(zip(sweep["algorithm"], sweep["roll_model"], strict=True))
        if a == "basic" and m == model and np.isfinite(sweep.get("crossover_hz", [np.nan])[i])
    ]
    if not sel or key not in sweep:
        return [], None
    lam = np.array([sweep["lambda"][i] for i in sel])
    fc = np.array([sweep["crossover_hz"][i] for i in sel])
    val = np.array([sweep[key][i] for i in sel], dtype=float)
    runs = np.array([sweep["run"][i] for i in sel])
    per = []
    for r in dict.fromkeys(runs.tolist()):
        m = (runs == r) & np.isfinite(val)
        if m.any():
            j = int(np.flatnonzero(m)[np.argmin(val[m])])
            per.append(
                {
                    "run": r,
                    "lambda": float(lam[j]),
                    "crossover_hz": float(fc[j]),
                    "objective": float(val[j]),
                }
            )
    pairs = sorted(set(zip(lam.tolist(), fc.tolist(), strict=True)))
    means = [np.nanmean(val[(lam == a) & (fc == b)]) for a, b in pairs]
    if not np.isfinite(means).any():
        return per, None
    k = int(np.nanargmin(means))
    return per, {"lambda": pairs[k][0], "crossover_hz": pairs[k][1], "objective": float(means[k])}


def pair_cv(sweep: dict[str, list], model: str, key: str) -> list[dict[str, float]]:
    """Leave-one-run-out for the fused roll's (λ, crossover): chosen on the others, scored held out."""
    out = []
    runs = list(dict.fromkeys(sweep["run"]))
    if len(runs) < 2:
        return out
    for r in runs:
        keep = [i for i, rr in enumerate(sweep["run"]) if rr != r]
        others = {k: [v[i] for i in keep] for k, v in sweep.items()}
        _, pair = best_pair(others, model, key)
        per, _ = best_pair(
            {k: [v[i] for i in range(len(v)) if sweep["run"][i] == r] for k, v in sweep.items()},
            model,
            key,
        )
        if pair is None or not per:
            continue
        held = [
            sweep[key][i]
            for i in range(len(sweep["run"]))
            if sweep["run"][i] == r
            and sweep["roll_model"][i] == model
            and sweep["lambda"][i] == pair["lambda"]
            and sweep["crossover_hz"][i] == pair["crossover_hz"]
        ]
        if held:
            out.append({"held_out": float(held[0]), "own": per[0]["objective"]})
    return out
