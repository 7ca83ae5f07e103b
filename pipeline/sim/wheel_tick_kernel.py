"""Compiled Newton iteration of :func:`pipeline.sim.wheel_sensor.wheel_tick_times`.

The same safeguarded Newton steps as the array form it replaced (every tick stepped while any
still moves by 1e-12 s or more, at most ``iterations`` times), evaluating the wheel angle and
rate polynomials as SciPy's ``PPoly`` does (the same interval, powers of the offset
summed from the constant term up, NaN outside the knots: the interpolants do not extrapolate),
so the tick times are the same to the last bit. On 21 000 ticks of a 120 s ride at 1 kHz the
array form took 0.11 s and a loop of the same sweeps 0.07 s; :func:`newton_crossings` steps
each tick alone instead (3.5× faster on the default campaign's ticks).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.jit import numba


@numba.njit(inline="always")
def _ppoly_at(c: np.ndarray, knots: np.ndarray, xv: float, hint: int) -> float:
    """``PPoly(c, knots, extrapolate=False)(xv)`` (scipy.interpolate._ppoly.evaluate, dx = 0).

    The interval is the one with knots[i] <= xv < knots[i + 1] (the last one for xv at the last
    knot), as SciPy's search finds it; it is walked to from ``hint``, the tick's starting
    interval, which its bracket never leaves by more than a step or two (a bisection of the
    whole knot array per evaluation made the loop slower than the array form)."""
    n = knots.size
    if not (knots[0] <= xv <= knots[n - 1]):  # also NaN
        return math.nan
    i = hint
    while i > 0 and xv < knots[i]:
        i -= 1
    while i < n - 2 and xv >= knots[i + 1]:
        i += 1
    s = xv - knots[i]
    k = c.shape[0]
    res = 0.0
    z = 1.0
    for kp in range(k):
        res = res + c[k - kp - 1, i] * z
        if kp < k - 1:
            z *= s
    return res


@numba.njit(inline="always")
def _newton_step(knots, c_angle, c_rate, target, k, x, lo, hi):
    """One safeguarded Newton step of one tick: the new (x, lo, hi)."""
    f = _ppoly_at(c_angle, knots, x, k) - target
    if f < 0:
        lo = x
    if f >= 0:
        hi = x
    d = _ppoly_at(c_rate, knots, x, k)
    xn = x - f / d
    if not math.isfinite(xn) or xn <= lo or xn >= hi:
        xn = 0.5 * (lo + hi)
    return xn, lo, hi


@numba.njit(nogil=True, error_model="numpy")
def _tick_steps(knots, c_angle, c_rate, target, k, x, lo, hi, sweeps, hist):
    """Step one tick up to ``sweeps`` times: ``hist[s]`` = (x, lo, hi) after s steps. Returns
    (s_last, period, mask): the last state written; ``period`` 1 or 2 where the state repeats
    (hist[s_last] = hist[s_last - period]: the step is a function of (x, lo, hi) alone, so from
    s_last - period on the states cycle), else 0; bit i of ``mask``: step i moved the tick by
    1e-12 s or more, or by NaN (what keeps the sweep going), the cycle's steps included."""
    mask = np.int64(0)
    hist[0, 0], hist[0, 1], hist[0, 2] = x, lo, hi
    for it in range(sweeps):
        xn, lon, hin = _newton_step(knots, c_angle, c_rate, target, k, x, lo, hi)
        step = abs(xn - x)
        bad = math.isnan(step) or step >= 1e-12
        if bad:
            mask |= np.int64(1) << it
        x, lo, hi = xn, lon, hin
        s = it + 1
        hist[s, 0], hist[s, 1], hist[s, 2] = x, lo, hi
        period = 0
        if x == hist[s - 1, 0] and lo == hist[s - 1, 1] and hi == hist[s - 1, 2]:
            period = 1
        elif s >= 2 and x == hist[s - 2, 0] and lo == hist[s - 2, 1] and hi == hist[s - 2, 2]:
            period = 2
        if period:
            if bad:  # every later step of the cycle is as large
                mask |= ((np.int64(1) << sweeps) - 1) & ~((np.int64(1) << s) - 1)
            return s, period, mask
    return sweeps, 0, mask


@numba.njit(inline="always")
def _row_at(s_last, period, s):
    """The row of hist (:func:`_tick_steps`) holding the state after s steps, or -1."""
    if s <= s_last:
        return s
    if period == 0:
        return -1
    start = s_last - period
    return start + (s - start) % period


@numba.njit(cache=True, nogil=True, error_model="numpy")
def newton_crossings(
    knots: np.ndarray,
    c_angle: np.ndarray,
    c_rate: np.ndarray,
    target: np.ndarray,
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    interval: np.ndarray,
    iterations: int,
) -> None:
    """θ(x) = target for every tick, in place in ``x`` (brackets ``lo``, ``hi`` in place too);
    ``interval``: each tick's starting knot interval (where its bracket starts).

    The result is that of sweeping every tick once per sweep until a sweep moves none by
    1e-12 s or more (nor by NaN), at most ``iterations`` (<= 62) sweeps; on the campaign's
    ticks that is 30 sweeps, the ticks' brackets halving round their ulp dance. Each tick is
    stepped alone until its state repeats (:func:`_tick_steps`, about 40 steps) and its state
    at the sweep count known so far is kept: that count (the first sweep no tick seen moves)
    only grows, and the few ticks kept at an earlier count are stepped again at the end."""
    n = x.size
    if iterations < 1 or iterations > 62:
        raise ValueError("newton_crossings: iterations must be in 1..62")
    hist = np.empty((iterations + 1, 3))
    kept_at = np.empty(n, np.int64)
    settled = np.empty(n, np.int64)  # steps after which the state cycles (-1: never seen)
    cycle = np.empty(n, np.int64)
    xs = np.empty(n)
    los = np.empty(n)
    his = np.empty(n)
    any_bad = np.int64(0)
    sweeps = 1
    for j in range(n):
        s_last, period, m = _tick_steps(
            knots, c_angle, c_rate, target[j], interval[j], x[j], lo[j], hi[j], iterations, hist
        )
        any_bad |= m
        while sweeps < iterations and (any_bad >> (sweeps - 1)) & 1:
            sweeps += 1  # sweep `sweeps` is the first that no tick so far moves
        row = _row_at(s_last, period, sweeps)
        xs[j], los[j], his[j] = hist[row, 0], hist[row, 1], hist[row, 2]
        kept_at[j] = sweeps
        settled[j] = s_last - period if period else -1
        cycle[j] = period
    for j in range(n):
        same = kept_at[j] == sweeps
        if not same and settled[j] >= 0 and min(kept_at[j], sweeps) >= settled[j]:
            same = (kept_at[j] - sweeps) % cycle[j] == 0
        if not same:
            s_last, period, _ = _tick_steps(
                knots, c_angle, c_rate, target[j], interval[j], x[j], lo[j], hi[j], sweeps, hist
            )
            row = _row_at(s_last, period, sweeps)
            xs[j], los[j], his[j] = hist[row, 0], hist[row, 1], hist[row, 2]
        x[j], lo[j], hi[j] = xs[j], los[j], his[j]
