"""Speed sources: the integrated forward accelerometer, wheel ticks, and rest-interval biases.

* :func:`speed_from_accel` — D.26 with the linear adjustment of Fig. 11;
* :func:`suppress_residual_speed` — the speed circuit's residual reading at rest (Fig. 16) zeroed;
* :func:`speed_from_ticks` — E.2 / E.3 from rear-wheel tick times, R = r₁ + r₂ cos φ (E.1);
* :func:`bias_from_rest_intervals` — a time-varying bias from every stationary interval.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from numpy.typing import NDArray

from pipeline.core.conditioning import Interval, bias_from_interval, sample_rate_hz


def _cumtrapz(t_ns: NDArray[np.int64], x: NDArray) -> NDArray:
    dt = np.diff(np.asarray(t_ns, dtype=np.int64)) * 1e-9
    out = np.zeros(x.shape, dtype=np.float64)
    np.cumsum(0.5 * (x[1:] + x[:-1]) * dt, out=out[1:])
    return out


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """[start, stop) index runs of True."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def speed_from_accel(
    t_ns: NDArray[np.int64], accel_forward: NDArray, rest_mask: NDArray
) -> NDArray:
    """Forward speed from the forward accelerometer, D.26, with the linear adjustment (Fig. 11).

    D.26 reads v̂₁(t) = v̂₁(t₀) − ∫ŝ₁ dτ with the thesis's s = −f; our ``accel_forward`` is the
    specific force f₁ (m/s², FRD x), so w(t) = ∫f₁ dτ (trapezoidal; the gravity leak −θ s₃ of
    D.29 is not corrected: the forward axis is assumed level). Then, exactly:

    1. every sample in ``rest_mask`` gets u = 0;
    2. on each motion segment between two rest runs — from the last rest sample a of one run to
       the first rest sample b of the next — u(t) = w(t) − w(t_a) − (w(t_b) − w(t_a))
       (t − t_a)/(t_b − t_a): the straight line through the integral at both rest end points is
       removed, so u(t_a) = u(t_b) = 0 and a constant accelerometer bias (a linear drift of w) is
       removed exactly;
    3. motion before the first rest run (after the last) is anchored at that run's first (last)
       sample only: u = w − w(anchor), without drift removal (one end point is unknown).

    Raises ValueError when ``rest_mask`` has no rest sample (nothing to anchor the speed to).
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    f1 = np.asarray(accel_forward, dtype=np.float64)
    rest = np.asarray(rest_mask, dtype=bool)
    if f1.shape != t_ns.shape or rest.shape != t_ns.shape:
        raise ValueError("t_ns, accel_forward and rest_mask must have the same shape (n,)")
    runs = _runs(rest)
    if not runs:
        raise ValueError("speed_from_accel needs at least one rest sample to anchor the speed")
    w = _cumtrapz(t_ns, f1)  # D.26 with s₁ = −f₁
    t = (t_ns - t_ns[0]) * 1e-9
    u = np.zeros_like(w)
    first_a = runs[0][0]
    if first_a > 0:  # leading motion: anchored at the first rest sample only
        u[:first_a] = w[:first_a] - w[first_a]
    for (_, stop0), (start1, _) in pairwise(runs):
        a, b = stop0 - 1, start1  # last rest sample before, first rest sample after the motion
        seg = slice(a, b + 1)
        frac = (t[seg] - t[a]) / (t[b] - t[a])
        u[seg] = w[seg] - w[a] - (w[b] - w[a]) * frac
    last_b = runs[-1][1] - 1
    if last_b < t.size - 1:  # trailing motion: anchored at the last rest sample only
        u[last_b + 1 :] = w[last_b + 1 :] - w[last_b]
    u[rest] = 0.0
    return u


def suppress_residual_speed(u: NDArray, rest_mask: NDArray) -> NDArray:
    """The speed circuit's residual reading at rest (Fig. 16) set to zero: u = 0 where at rest."""
    out = np.array(u, dtype=np.float64, copy=True)
    out[np.asarray(rest_mask, dtype=bool)] = 0.0
    return out


def e3_weights(dt_prev: NDArray, dt_cur: NDArray) -> NDArray:
    """The factor multiplying RΦ in E.3, as derived (see :func:`speed_from_ticks`).

    (Δt_{i−1}² + 2Δt_{i−1}Δt_i − Δt_i²) / ((Δt_{i−1} + Δt_i) Δt_{i−1} Δt_i).
    """
    h1, h2 = dt_prev, dt_cur
    return (h1**2 + 2 * h1 * h2 - h2**2) / ((h1 + h2) * h1 * h2)


def speed_from_ticks(
    t_tick_ns: NDArray[np.int64],
    increment_rad: float,
    radius_m: float | NDArray,
    *,
    formula: str = "E.2",
) -> tuple[NDArray[np.int64], NDArray]:
    """Contact-point speed at the tick times from the rear-wheel ticks (Appendix E).

    Each tick t_i means the wheel turned Φ = ``increment_rad``, i.e. the contact point moved
    d = RΦ. ``radius_m`` is R, a scalar or one value per tick (R = r₁ + r₂ cos φ at t_i, E.1).

    * ``"E.2"``: v_i = RΦ/Δt_i, Δt_i = t_i − t_{i−1}: the mean speed over the last interval, exact
      at its midpoint, first order at t_i. Returned for ticks 1 … m−1.
    * ``"E.3"``: the derivative at t_i of the quadratic through the distances (0, d, 2d) at
      (t_{i−2}, t_{i−1}, t_i) (three-point backward difference, unequal steps h₁ = Δt_{i−1},
      h₂ = Δt_i): v_i = RΦ (h₁² + 2h₁h₂ − h₂²)/((h₁ + h₂)h₁h₂). Exact for constant acceleration.
      Returned for ticks 2 … m−1.

    Thesis typo: E.3 is printed with 2(Δt_{i−1})² in place of (Δt_{i−1})². The Lagrange weights of
    the quadratic are h₂/(h₁(h₁+h₂)), −(h₁+h₂)/(h₁h₂), (h₁+2h₂)/(h₂(h₁+h₂)) on (0, d, 2d), giving
    d·[2h₁(h₁+2h₂) − (h₁+h₂)²]/(h₁h₂(h₁+h₂)) = d(h₁² + 2h₁h₂ − h₂²)/(…). Check at constant speed
    (h₁ = h₂ = h): the derived factor is 1/h, the printed one 3/(2h) (50 % too fast), so the
    printed form cannot be right. The derived form is implemented.

    Returns (t_ns, v) at the ticks where the formula is defined.
    """
    t = np.asarray(t_tick_ns, dtype=np.int64)
    need = {"E.2": 2, "E.3": 3}.get(formula)
    if need is None:
        raise ValueError(f"formula must be 'E.2' or 'E.3', got {formula!r}")
    if t.ndim != 1 or t.size < need:
        raise ValueError(f"{formula} needs at least {need} tick times, got {t.size}")
    dt = np.diff(t) * 1e-9
    if np.any(dt <= 0):
        raise ValueError("tick times must be strictly increasing")
    r = np.broadcast_to(np.asarray(radius_m, dtype=np.float64), t.shape)
    d = r * increment_rad
    if formula == "E.2":
        return t[1:], d[1:] / dt  # eq. E.2
    return t[2:], d[2:] * e3_weights(dt[:-1], dt[1:])  # eq. E.3 (corrected)


def bias_from_rest_intervals(
    t_ns: NDArray[np.int64], x: NDArray, intervals: list[Interval], trim: float
) -> NDArray:
    """A time-varying bias b(t) from every stationary interval.

    Each interval gives the mean of ``x`` over it, ``trim`` seconds dropped at both ends
    (:func:`pipeline.core.conditioning.bias_from_interval`), placed at the interval's mid time
    (t_start + t_stop)/2. b(t) interpolates these linearly in time between consecutive midpoints
    and is held constant before the first and after the last. ``x`` is (n,) or (n, k); the result
    has its shape.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    x = np.asarray(x, dtype=np.float64)
    if not intervals:
        raise ValueError("bias_from_rest_intervals needs at least one stationary interval")
    fs = sample_rate_hz(t_ns)
    ivs = sorted(intervals, key=lambda iv: iv.t_start_ns)
    means = np.array([bias_from_interval(x, iv, trim, fs) for iv in ivs])
    t_mid = np.array([0.5 * (iv.t_start_ns + iv.t_stop_ns) for iv in ivs]) - t_ns[0]
    tq = (t_ns - t_ns[0]).astype(np.float64)
    if x.ndim == 1:
        return np.interp(tq, t_mid, means)  # constant beyond the end midpoints
    return np.column_stack([np.interp(tq, t_mid, means[:, j]) for j in range(x.shape[1])])
