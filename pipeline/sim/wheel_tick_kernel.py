"""Compiled Newton iteration of :func:`pipeline.sim.wheel_sensor.wheel_tick_times`.

The same safeguarded Newton steps as the array form it replaced (every tick stepped while any
still moves by 1e-12 s or more, at most ``iterations`` times), evaluating the wheel angle and
rate polynomials as SciPy's ``PPoly`` does (the same interval, powers of the offset
summed from the constant term up, NaN outside the knots: the interpolants do not extrapolate),
so the tick times are the same to the last bit. On 21 000 ticks of a 120 s ride at 1 kHz
(every tick stepped 60 times: the safeguard lets converged ticks oscillate by an ulp, so the
1e-12 s stop is rarely met) the array form took 0.11 s and this loop 0.07 s.
"""

from __future__ import annotations

import math

import numba
import numpy as np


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
    ``interval``: each tick's starting knot interval (where its bracket starts)."""
    n = x.size
    for _ in range(iterations):
        step_max = 0.0
        nan_step = False
        for j in range(n):
            xj = x[j]
            k = interval[j]
            f = _ppoly_at(c_angle, knots, xj, k) - target[j]
            if f < 0:
                lo[j] = xj
            if f >= 0:
                hi[j] = xj
            d = _ppoly_at(c_rate, knots, xj, k)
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
