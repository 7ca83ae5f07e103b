"""Calibration from a reference trajectory, with an honest split (issue #27).

A log with GNSS holds what the two sensors cannot observe: the speed's calibration (a wheel's
radius, a logger's scale; each percent is 1 m of along-track error per 100 m), the yaw gyro's
scale and residual bias, and λ for that machine. Fitted on a log and scored on the same log, a
constant grades its own homework; so every fit here is given the samples it may use
(:func:`split_masks`), and the scores the samples it may not.

What is fitted, from the reference's ground speed V and course rate ψ̇_ref on the IMU clock:

* speed scale k_u = ΣV / Σu over the calibration samples: a ratio of distances, which is what
  the along-track error of a dead-reckoned path depends on (a median of ratios would weight a
  slow crawl like a fast straight);
* yaw gyro: ω₃ = k_ω ψ̇_ref cos φ + b (eq. 1 with a scale and a bias), a least-squares line;
* λ: the value whose yaw rate ψ̇ = ω/cos φ, sin φ = λuω/g (eqs. 2, 3), best follows ψ̇_ref.

Each ± is a delete-one-block jackknife over blocks of ``block_s`` seconds of calibration
samples: neighbouring samples are not independent (a GNSS course is smoothed over a second or
more, a speed error persists along a straight), blocks of several seconds nearly are, and the
jackknife carries the ratio's and the line's non-linearity. With fewer than 3 blocks there is
no ± (None), and the fit says so.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.frames import G

#: Fewest jackknife blocks for a ±.
MIN_BLOCKS = 3


@dataclass(frozen=True)
class Fit:
    """A calibrated value, its jackknife standard error (None: too few blocks) and support."""

    value: float
    sigma: float | None
    samples: int
    blocks: int
    #: A grid fit whose least cost is at the grid's first or last value: the cost may still
    #: fall outside the grid, so the value is a bound, not an estimate (and has no ±).
    at_edge: bool = False


def split_masks(
    t_ns: NDArray[np.int64],
    moving: NDArray[np.bool_],
    split: str,
    seconds: float,
    block_s: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """The samples a calibration may use and the samples a score may use, for one run.

    ``window``: the first ``seconds`` of motion calibrate, everything after is scored (so a
    calibration is always fitted before the outages it serves). ``blocks``: alternate blocks
    of ``block_s`` seconds from the first motion, even ones calibrate, odd ones are scored.
    ``other_runs``: none of this run calibrates (its vehicle's other runs do), all of it is
    scored. ``none``: nothing calibrates, everything is scored.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    m = np.asarray(moving, bool)
    if split in ("none", "other_runs") or not m.any():
        return np.zeros(t.size, bool), np.ones(t.size, bool)
    rel = (t - t[int(np.argmax(m))]) * 1e-9
    if split == "window":
        dt = np.diff(t, prepend=t[0]) * 1e-9
        moved = np.cumsum(np.where(m, dt, 0.0))
        cal = moved <= seconds
        return cal, ~cal
    if split == "blocks":
        even = (np.floor(np.maximum(rel, 0.0) / block_s) % 2) == 0
        return even, ~even
    raise ValueError(f"calibration.split: unknown split {split!r}")


def block_labels(
    t_ns: NDArray[np.int64], use: NDArray[np.bool_], block_s: float, first: int = 0
) -> NDArray[np.int64]:
    """The jackknife block of each sample in ``use`` (spans of ``block_s`` seconds, numbered
    from ``first``), -1 for the samples not used. Runs put side by side number on from the
    last run's highest label, so no block straddles two runs."""
    t = np.asarray(t_ns, dtype=np.int64)
    use = np.asarray(use, bool)
    if not use.any():
        return np.full(t.size, -1, np.int64)
    rel = (t - t[np.argmax(use)]) * 1e-9
    lab = first + np.floor(np.maximum(rel, 0.0) / block_s).astype(np.int64)
    return np.where(use, lab, -1)


def jackknife(
    estimate: Callable[[NDArray[np.bool_]], float | None],
    labels: NDArray[np.int64],
) -> tuple[float | None, float | None, int]:
    """``estimate`` on all labelled samples, its delete-one-block jackknife σ, and the number
    of blocks (Efron & Tibshirani, *An Introduction to the Bootstrap*, 1993, ch. 11)."""
    use = labels >= 0
    full = estimate(use)
    blocks = np.unique(labels[use])
    if full is None or blocks.size < MIN_BLOCKS:
        return full, None, int(blocks.size)
    loo = np.array([estimate(use & (labels != b)) for b in blocks], dtype=np.float64)
    loo = loo[np.isfinite(loo)]
    k = loo.size
    if k < MIN_BLOCKS:
        return full, None, int(blocks.size)
    return full, float(np.sqrt((k - 1) / k * np.sum((loo - loo.mean()) ** 2))), int(k)


def fit_speed_scale(ref_speed: NDArray, u: NDArray, labels: NDArray[np.int64]) -> Fit | None:
    """k_u = ΣV / Σu over ``use`` (a distance ratio): the factor the logged speed is short by."""

    def est(sel: NDArray[np.bool_]) -> float | None:
        su = float(np.sum(u[sel]))
        return float(np.sum(ref_speed[sel]) / su) if su > 0 else None

    v, s, k = jackknife(est, labels)
    return None if v is None else Fit(v, s, int((labels >= 0).sum()), k)


def fit_yaw_gyro(
    omega: NDArray,
    course_rate: NDArray,
    roll: NDArray,
    labels: NDArray[np.int64],
    fit_scale: bool,
) -> tuple[Fit | None, Fit | None]:
    """The yaw gyro's scale k_ω and bias b from ω₃ = k_ω ψ̇_ref cos φ + b (eq. 1), by least
    squares over the labelled samples; with ``fit_scale`` false, k_ω = 1 and b is the mean
    residual. Returns (scale or None, bias)."""
    x = np.asarray(course_rate) * np.cos(roll)
    w = np.asarray(omega, np.float64)

    def line(sel: NDArray[np.bool_]) -> tuple[float, float] | None:
        if sel.sum() < 20:
            return None
        if not fit_scale:
            return 1.0, float(np.mean(w[sel] - x[sel]))
        xs, ws = x[sel], w[sel]
        vx = float(np.var(xs))
        if vx <= 1e-8:  # no turns: the scale is not observable
            return None
        k = float(np.mean((xs - xs.mean()) * (ws - ws.mean())) / vx)
        return k, float(ws.mean() - k * xs.mean())

    lab = labels
    n = int((labels >= 0).sum())
    out = []
    for i in (0, 1):

        def part(sel: NDArray[np.bool_], i: int = i) -> float | None:
            r = line(sel)
            return None if r is None else r[i]

        v, s, k = jackknife(part, lab)
        out.append(None if v is None else Fit(v, s, n, k))
    return (out[0] if fit_scale else None), out[1]


def fit_lambda(
    u: NDArray,
    omega: NDArray,
    course_rate: NDArray,
    labels: NDArray[np.int64],
    grid: NDArray,
    max_roll_rad: float,
) -> Fit | None:
    """λ whose Basic yaw rate ψ̇ = ω/cos φ, sin φ = λuω/g (eqs. 2, 3), best follows the
    reference's course rate over the labelled samples (least squares on the grid, refined by a parabola)."""
    u = np.asarray(u, np.float64)
    w = np.asarray(omega, np.float64)
    r = np.asarray(course_rate, np.float64)
    lim = np.sin(max_roll_rad)
    on = labels >= 0
    blocks, col = np.unique(labels[on], return_inverse=True)
    if on.sum() < 20:
        return None
    s0 = u[on] * w[on] / G
    # The squared residual of every grid λ summed per block, once (memory: grid × blocks): the
    # cost of any set of blocks is then a sum of columns.
    cost = np.zeros((grid.size, blocks.size))
    for i, lam in enumerate(grid):
        e = w[on] / np.sqrt(1 - np.clip(lam * s0, -lim, lim) ** 2) - r[on]
        cost[i] = np.bincount(col, weights=e * e, minlength=blocks.size)

    return grid_fit(cost, grid, int(on.sum()))


def _vertex(x: NDArray, c: NDArray) -> float:
    """The grid point of least cost, refined by the parabola through it and its neighbours
    (the grid may be uneven: a crossover grid is spaced in log f)."""
    i = int(np.argmin(c))
    if 0 < i < x.size - 1:
        x0, x1, x2 = x[i - 1], x[i], x[i + 1]
        c0, c1, c2 = c[i - 1], c[i], c[i + 1]
        num = (x1 - x0) ** 2 * (c1 - c2) - (x1 - x2) ** 2 * (c1 - c0)
        den = (x1 - x0) * (c1 - c2) - (x1 - x2) * (c1 - c0)
        if den != 0:
            v = x1 - 0.5 * num / den
            if x0 <= v <= x2:
                return float(v)
    return float(x[i])


def grid_fit(cost: NDArray, grid: NDArray, samples: int, log: bool = False) -> Fit:
    """The grid value of least total cost (``cost``: grid × jackknife blocks, each block's
    summed squared residual), refined by a parabola (in log of the value with ``log``), and
    its delete-one-block jackknife σ (leaving a block out is subtracting its column)."""
    x = np.log(grid) if log else np.asarray(grid, np.float64)

    def best(c: NDArray) -> float:
        v = _vertex(x, c)
        return float(np.exp(v)) if log else v

    total = cost.sum(axis=1)
    full = best(total)
    k = cost.shape[1]
    i = int(np.argmin(total))
    if i in (0, x.size - 1):
        return Fit(full, None, samples, int(k), at_edge=True)
    if k < MIN_BLOCKS:
        return Fit(full, None, samples, int(k))
    loo = np.array([best(total - cost[:, j]) for j in range(k)])
    sigma = float(np.sqrt((k - 1) / k * np.sum((loo - loo.mean()) ** 2)))
    return Fit(full, sigma, samples, int(k))


def fit_crossover(
    yaw_rate: NDArray, course_rate: NDArray, labels: NDArray[np.int64], grid: NDArray
) -> Fit | None:
    """The fused roll's crossover [Hz]: the grid value whose Basic yaw rate ψ̇ = ω/cos φ (eq. 3,
    φ the fused roll at that crossover; ``yaw_rate``: grid × samples) best follows the
    reference's course rate over the labelled samples, by least squares, refined in log f (a
    crossover is a time constant: 0.05 and 0.1 Hz are as far apart as 0.1 and 0.2)."""
    on = labels >= 0
    if on.sum() < 20:
        return None
    _, col = np.unique(labels[on], return_inverse=True)
    k = int(col.max()) + 1
    e = np.asarray(yaw_rate, np.float64)[:, on] - np.asarray(course_rate, np.float64)[on]
    cost = np.stack([np.bincount(col, weights=r * r, minlength=k) for r in e])
    return grid_fit(cost, np.asarray(grid, np.float64), int(on.sum()), log=True)


#: A fused roll model's fitted crossover is in the calibration under ``<model>_crossover_hz``.
CROSSOVER_SUFFIX = "_crossover_hz"

#: A correction is applied only where it differs from "no correction" by more than this many σ.
SIGNIFICANT_SIGMAS = 2.0
#: What each correction leaves unchanged.
NO_CORRECTION = {"speed_scale": 1.0, "gyro_scale": 1.0, "gyro_bias_rad_s": 0.0}


def significant(fit: dict, null: float) -> bool:
    """Whether a fitted correction is told apart from ``null`` by its ±.

    A correction within 2σ of no correction is mostly its own noise: applied, it adds that noise
    (a residual gyro bias of 0.8 ± 1.5 mrad/s turns a 60 s outage's end 10 m sideways). Without
    a ± (too few blocks) there is nothing to test against, and the fit is applied."""
    s = fit.get("sigma")
    return s is None or abs(fit["value"] - null) > SIGNIFICANT_SIGMAS * s


def _correction(cal: dict, key: str) -> float:
    f = cal.get(key)
    return f["value"] if f and f.get("applied", True) else NO_CORRECTION[key]


def apply_calibration(u: NDArray, omega: NDArray, cal: dict) -> tuple[NDArray, NDArray]:
    """The speed and yaw gyro with a calibration applied: u·k_u and (ω₃ − b)/k_ω (only the
    corrections marked applied, or without the mark)."""
    k_u = _correction(cal, "speed_scale")
    b = _correction(cal, "gyro_bias_rad_s")
    k_w = _correction(cal, "gyro_scale")
    return np.asarray(u) * k_u, (np.asarray(omega) - b) / k_w


def calibrated_navigate(navigate: dict[str, Any], cal: dict | None) -> dict[str, Any]:
    """The ``navigate`` section with an applied calibration's λ and fused crossovers
    (``<model>_crossover_hz``; each only where marked applied) in place of the configured
    ones; unchanged without one."""
    if not cal or not cal.get("applied"):
        return navigate
    out = dict(navigate)
    lam = cal.get("lambda")
    if lam and lam.get("applied", True):
        out["lambda"] = lam["value"]
    rp = dict(navigate.get("roll_params", {}))
    for key, fit in cal.items():
        if key.endswith(CROSSOVER_SUFFIX) and isinstance(fit, dict) and fit.get("applied", True):
            model = key.removesuffix(CROSSOVER_SUFFIX)
            rp[model] = {**rp.get(model, {}), "crossover_hz": fit["value"]}
    out["roll_params"] = rp
    return out


def in_spans(t_ns: NDArray[np.int64], spans: list[list[int]]) -> NDArray[np.bool_]:
    """Which stamps lie in any of the closed [start, stop] spans [ns]."""
    t = np.asarray(t_ns, dtype=np.int64)
    m = np.zeros(t.size, bool)
    for a, b in spans:
        m |= (t >= a) & (t <= b)
    return m


def overlaps_spans(
    t_start_ns: NDArray[np.int64], t_end_ns: NDArray[np.int64], spans: list[list[int]]
) -> NDArray[np.bool_]:
    """Which [start, end] intervals overlap any span: an outage scored there would be scored on
    samples its calibration used."""
    a, b = np.asarray(t_start_ns, np.int64), np.asarray(t_end_ns, np.int64)
    m = np.zeros(a.size, bool)
    for s0, s1 in spans:
        m |= (a <= s1) & (b >= s0)
    return m
