"""Scores of a path against the survey: signed cross-track error statistics and time on the road.

All statistics are computed over the whole run, at-rest samples included, so two algorithms on the
same run are always scored over the same samples.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def distance_travelled(t_ns: NDArray[np.int64], u: NDArray) -> NDArray[np.float64]:
    """Cumulative ∫u dt [m] along the last axis (trapezoidal), starting at 0."""
    dt = np.diff(np.asarray(t_ns, dtype=np.int64)) * 1e-9
    out = np.zeros(np.shape(u), dtype=np.float64)
    np.cumsum(0.5 * (u[..., 1:] + u[..., :-1]) * dt, axis=-1, out=out[..., 1:])
    return out


def first_lap_index(dist: NDArray[np.float64], lap_length_m: float) -> int | None:
    """First sample at which the distance travelled reaches one lap of the centreline."""
    i = int(np.searchsorted(dist, lap_length_m))
    return i if i < dist.size else None


def xte_scores(
    t_ns: NDArray[np.int64],
    xte: NDArray[np.float64],
    dist: NDArray[np.float64],
    half_width_m: float,
    lap_index: int | None,
) -> dict[str, NDArray | float]:
    """Cross-track scores; ``xte`` may be (n,) or (k, n) for k paths over the same samples.

    Returns RMS, 95th percentile and maximum of |XTE|, the fraction of samples with
    |XTE| ≤ half road width, the time and distance until the path first leaves the road (NaN if it
    never does), and whether it stays on the road through the first full lap.
    """
    a = np.abs(np.atleast_2d(xte))
    n = a.shape[-1]
    t_s = (np.asarray(t_ns, dtype=np.int64) - int(t_ns[0])) * 1e-9
    off = a > half_width_m
    left = off.any(axis=-1)
    first = np.argmax(off, axis=-1)
    k95 = int(np.ceil(0.95 * n)) - 1  # nearest-rank 95th percentile
    p95 = np.partition(a, k95, axis=-1)[:, k95]
    out = {
        "xte_rms_m": np.sqrt(np.mean(a**2, axis=-1)),
        "xte_p95_m": p95,
        "xte_max_m": a.max(axis=-1),
        "on_road_fraction": 1.0 - off.mean(axis=-1),
        "time_to_leave_road_s": np.where(left, t_s[first], np.nan),
        "distance_to_leave_road_m": np.where(left, dist[first], np.nan),
        "on_road_first_lap": (
            ~off[:, : lap_index + 1].any(axis=-1)
            if lap_index is not None
            else np.zeros(a.shape[0], bool)
        ),
    }
    if np.ndim(xte) == 1:
        return {k: v[0].item() for k, v in out.items()}
    return out
