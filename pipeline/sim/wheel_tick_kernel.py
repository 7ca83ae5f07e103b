"""Compiled Newton iteration of :func:`pipeline.sim.wheel_sensor.wheel_tick_times`.

The same safeguarded Newton steps as the array form it replaced (every tick stepped while any
still moves by 1e-12 s or more, at most ``iterations`` times), evaluating the wheel angle and
rate polynomials as SciPy's ``PPoly`` does (the interval by bisection, powers of the offset
summed from the constant term up, NaN outside the knots: the interpolants do not extrapolate),
so the tick times are the same to the last bit. The array form evaluated two piecewise
polynomials over every tick 60 times a run: a fifth of a simulated run's time.
"""

from __future__ import annotations

import math

import numba
import numpy as np


@numba.njit(inline="always")
def _ppoly_at(c: np.ndarray, knots: np.ndarray, xv: float) -> float:
    """``PPoly(c, knots, extrapolate=False)(xv)`` (scipy.interpolate._ppoly.evaluate, dx = 0)."""
    n = knots.size
    if not (knots[0] <= xv <= knots[n - 1]):  # also NaN
        return math.nan
    i = np.searchsorted(knots, xv, side="right") - 1
    if i > n - 2:
        i = n - 2
    s = xv - knots[i]
    k = c.shape[0]
    res = 0.0
    z = 1.0
    for kp in range(k):
        res = res + c[k - kp - 1, i] * z
        if kp < k - 1:
            z *= s
    return res


@numba.njit(cache=True, nogil=True, error_model="numpy")
def newton_crossings(
    knots: np.ndarray,
    c_angle: np.ndarray,
    c_rate: np.ndarray,
    target: np.ndarray,
    x: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    iterations: int,
) -> None:
    """θ(x) = target for every tick, in place in ``x`` (brackets ``lo``, ``hi`` in place too)."""
    n = x.size
    for _ in range(iterations):
        step_max = 0.0
        nan_step = False
        for j in range(n):
            xj = x[j]
            f = _ppoly_at(c_angle, knots, xj) - target[j]
            if f < 0:
                lo[j] = xj
            if f >= 0:
                hi[j] = xj
            d = _ppoly_at(c_rate, knots, xj)
            xn = xj - f / d
            if not math.isfinite(xn) or xn <= lo[j] or xn >= hi[j]:
                xn = 0.5 * (lo[j] + hi[j])
            step = abs(xn - xj)
            if math.isnan(step):
                nan_step = True
            elif step > step_max:
                step_max = step
            x[j] = xn
        if not nan_step and step_max < 1e-12:
            break
