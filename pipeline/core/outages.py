"""The GNSS-outage score (issue #27): how far a dead-reckoned path drifts when the reference drops out.

The question a two-sensor user asks of a log with GNSS: when the fix is lost (a tunnel, an urban
canyon, a receiver reset), how long does the dead-reckoned path stay within X m? For each
outage length L and each start t₀ (every ``every_s`` seconds of motion), the path takes the
reference's position and course at t₀ and dead-reckons through [t₀, t₀ + L]; the score is the
position error at t₀ + L against the reference, split into along- and cross-track parts in the
reference's direction of travel there.

Why one navigation per variant serves every window: the Basic Algorithm's yaw rate ψ̇ = ω/cos φ
(eq. 3) and speed u do not depend on the pose, so the path from any start pose is the free path
(started anywhere) rotated by ψ_ref(t₀) − ψ(t₀) and translated onto the reference's position:
p(t) = p_ref(t₀) + R(Δψ)(p_free(t) − p_free(t₀)). That is exact for the integrator's samples, so
hundreds of windows cost one path and a few interpolations.

Frames and signs (``pipeline/__init__.py``): NED, x north, y east, course from north towards east;
the cross-track part is positive to the right of the reference's direction of travel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True)
class Windows:
    """Outage windows: start and end stamps [ns] and the outage length [s] of each."""

    t_start_ns: NDArray[np.int64]
    t_end_ns: NDArray[np.int64]
    length_s: NDArray[np.float64]


def outage_starts(
    t_ns: NDArray[np.int64],
    moving: NDArray[np.bool_],
    every_s: float,
) -> NDArray[np.int64]:
    """Start stamps every ``every_s`` seconds of motion: the first moving sample, then each sample
    at which the time spent moving since the last start reaches ``every_s``.

    Time spent standing does not count, so a ride with long stops is not scored mostly on
    outages that begin at a standstill (where any path is right for free)."""
    t = np.asarray(t_ns, dtype=np.int64)
    m = np.asarray(moving, bool)
    if t.size < 2 or not m.any():
        return np.zeros(0, np.int64)
    dt = np.diff(t, prepend=t[0])
    moving_ns = np.cumsum(np.where(m, dt, 0))  # grows only on moving samples; exact in ns
    i0 = int(np.argmax(m))
    k = (moving_ns - moving_ns[i0]) // round(every_s * 1e9)
    new = np.zeros(t.size, bool)
    new[i0] = True
    new[i0 + 1 :] = k[i0 + 1 :] > k[i0:-1]
    return t[new]


def outage_windows(
    starts_ns: NDArray[np.int64],
    lengths_s: list[float],
    t_last_ns: int,
) -> Windows:
    """Every (start, length) pair whose end lies within the data (``t_last_ns``)."""
    s = np.asarray(starts_ns, dtype=np.int64)
    t0 = np.repeat(s[None, :], len(lengths_s), axis=0).ravel()
    lengths = np.repeat(np.asarray(lengths_s, np.float64), s.size)
    t1 = t0 + np.round(lengths * 1e9).astype(np.int64)
    keep = t1 <= t_last_ns
    return Windows(t0[keep], t1[keep], lengths[keep])


def _at(t_ns: NDArray[np.int64], x: NDArray, t_q: NDArray[np.int64]) -> NDArray:
    """``x`` linearly interpolated at ``t_q`` (times relative to the first, in float seconds)."""
    t0 = int(t_ns[0])
    return np.interp((t_q - t0) * 1e-9, (t_ns - t0) * 1e-9, x)


def dead_reckoned_end(
    t_ns: NDArray[np.int64],
    x: NDArray,
    y: NDArray,
    psi: NDArray,
    win: Windows,
    x0: NDArray,
    y0: NDArray,
    psi0: NDArray,
) -> tuple[NDArray, NDArray]:
    """The end position of each window's path started at (``x0``, ``y0``, ``psi0``), from one free
    path (``t_ns``, ``x``, ``y``, ``psi``) started anywhere: a rigid motion of its segment."""
    xa, ya, pa = (_at(t_ns, v, win.t_start_ns) for v in (x, y, psi))
    xb, yb = _at(t_ns, x, win.t_end_ns), _at(t_ns, y, win.t_end_ns)
    d = np.asarray(psi0) - pa
    c, s = np.cos(d), np.sin(d)
    dx, dy = xb - xa, yb - ya
    return x0 + c * dx - s * dy, y0 + s * dx + c * dy


def constant_velocity_end(
    win: Windows, x0: NDArray, y0: NDArray, speed0: NDArray, course0: NDArray
) -> tuple[NDArray, NDArray]:
    """The end position of constant-velocity extrapolation from each window's start: what a
    receiver reports through a short loss of fix (its last velocity, held)."""
    return x0 + speed0 * np.cos(course0) * win.length_s, y0 + speed0 * np.sin(
        course0
    ) * win.length_s


def end_errors(
    x_est: NDArray, y_est: NDArray, x_ref: NDArray, y_ref: NDArray, course_ref: NDArray
) -> tuple[NDArray, NDArray, NDArray]:
    """Position error [m] at the windows' ends, and its along-track (positive ahead) and
    cross-track (positive to the right) parts in the reference's direction of travel there."""
    ex, ey = np.asarray(x_est) - x_ref, np.asarray(y_est) - y_ref
    c, s = np.cos(course_ref), np.sin(course_ref)
    return np.hypot(ex, ey), ex * c + ey * s, -ex * s + ey * c


def summarise(err: NDArray, lengths: NDArray, of_lengths: list[float]) -> dict[float, dict]:
    """Per outage length: the count, median and 95th percentile of the end errors."""
    out: dict[float, dict] = {}
    for L in of_lengths:
        e = np.asarray(err)[(np.asarray(lengths) == L) & np.isfinite(err)]
        out[float(L)] = {
            "windows": int(e.size),
            "median_m": float(np.median(e)) if e.size else None,
            "p95_m": float(np.percentile(e, 95)) if e.size else None,
        }
    return out
