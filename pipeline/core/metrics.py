"""Scores of a path against the survey: signed cross-track error statistics and time on the
road, along-track error per lap of the centreline, and corner cutting.

All statistics are computed over the whole run, at-rest samples included, so two algorithms on the
same run are always scored over the same samples. Positions are (x north, y east) in metres (NED);
a positive cross product x₁y₂ − y₁x₂ is a right (clockwise) turn, and the cross-track error (XTE)
of :meth:`pipeline.core.geometry.Polyline.cross_track_error` is positive right of travel.

* :func:`xte_scores` — cross-track error statistics, time and distance to leave the road.
* :func:`along_track_error_at_laps` / :func:`along_track_error_at_distance_laps` — along-track
  error per lap of the centreline, with and without a reference path.
* :func:`corner_cutting` — signed area between the path and the centreline at each corner pass
  (Kessler 2004 notes "consistent corner cutting" of the Basic Algorithm on the test track).

Metrics against a reference trajectory (ATE, drift, roll) are in
:mod:`pipeline.core.trajectory_metrics`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.core.geometry import Polyline, as_xy
from pipeline.core.trajectory_metrics import interpolate_reference

#: The survey scores :func:`xte_scores` and the sweep's compiled pass
#: (:func:`pipeline.core.sweep.sweep_lambda`) both give, by name. Here, not in that module, so
#: the sweep stage can name them without importing numba at start-up.
METRIC_KEYS = (
    "xte_rms_m",
    "xte_p95_m",
    "xte_max_m",
    "on_road_fraction",
    "time_to_leave_road_s",
    "distance_to_leave_road_m",
)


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


# --------------------------------------------------------------------------------------------
# 4. Along-track error per lap
# --------------------------------------------------------------------------------------------


def unwrap_along_track(along_m: ArrayLike, lap_length_m: float) -> NDArray[np.float64]:
    """Unwrap a closed centreline's along-track coordinate across the lap seam.

    Jumps larger than half a lap between consecutive samples are taken as seam crossings and
    removed by adding ± ``lap_length_m``; the first sample keeps its value in [0, lap).
    """
    s = np.asarray(along_m, dtype=np.float64)
    if not lap_length_m > 0:
        raise ValueError(f"lap_length_m must be positive, got {lap_length_m}")
    return np.unwrap(s, discont=0.5 * lap_length_m, period=lap_length_m)


def _crossing_times(t: NDArray[np.float64], s: NDArray[np.float64], level: float) -> float | None:
    """First time at which s(t) reaches ``level`` going up (linear between samples)."""
    k = int(np.argmax(s >= level))
    if s[k] < level:
        return None
    if k == 0:
        return float(t[0])
    f = (level - s[k - 1]) / (s[k] - s[k - 1])
    return float(t[k - 1] + f * (t[k] - t[k - 1]))


def along_track_error_at_laps(
    t_ns: ArrayLike,
    est_xy: ArrayLike,
    ref_t_ns: ArrayLike,
    ref_xy: ArrayLike,
    centreline: Polyline,
) -> list[dict[str, float | int]]:
    """Along-track error of the estimate each time the reference completes a lap.

    The along-track coordinate s of a position is that of its foot point on the centreline
    (:meth:`Polyline.cross_track_error`), measured in the centreline's vertex order, which must be
    the direction of travel; positive along-track error means the estimate is **ahead** of the
    reference. The reference is linearly interpolated in time to the estimate's stamps (samples
    outside its span are dropped). For a closed centreline both coordinates are unwrapped across
    the seam (:func:`unwrap_along_track`), the estimate's on the branch within half a lap of the
    reference's first value. Lap k (k = 1, 2, …) ends at the first time t_k at which the reference
    has advanced k·lap along the centreline from its start, S_ref(t_k) − S_ref(t₀) = k·lap (found by
    linear interpolation between samples); the error is S_est(t_k) − S_ref(t_k), S_est also
    interpolated linearly to t_k.

    Returns one dict per completed lap: ``lap``, ``t_ns``, ``along_track_error_m``,
    ``along_track_error_pct_of_lap``, ``ref_along_m`` and ``est_along_m`` (unwrapped).
    """
    est = as_xy(est_xy, "est_xy")
    t = np.asarray(t_ns, dtype=np.int64)
    if t.shape != (est.shape[0],):
        raise ValueError(f"t_ns has shape {t.shape} but est_xy has {est.shape[0]} samples")
    ref_i, inside = interpolate_reference(t, ref_t_ns, as_xy(ref_xy, "ref_xy"))
    keep = inside & np.isfinite(est).all(axis=1)
    if keep.sum() < 2:
        raise ValueError("along_track_error_at_laps: fewer than 2 samples in the reference's span")
    t, est, ref = t[keep], est[keep], ref_i[keep]
    lap = centreline.length_m()
    _, s_est = centreline.cross_track_error(est[:, 0], est[:, 1])
    _, s_ref = centreline.cross_track_error(ref[:, 0], ref[:, 1])
    if centreline.closed:
        s_ref = unwrap_along_track(s_ref, lap)
        s_est = unwrap_along_track(s_est, lap)
        s_est = s_est - lap * np.round((s_est[0] - s_ref[0]) / lap)
    tf = (t - t[0]).astype(np.float64)
    rows: list[dict[str, float | int]] = []
    k = 1
    while True:
        tk = _crossing_times(tf, s_ref - s_ref[0], k * lap)
        if tk is None:
            break
        sr = s_ref[0] + k * lap
        se = float(np.interp(tk, tf, s_est))
        rows.append(
            {
                "lap": k,
                "t_ns": int(t[0] + round(tk)),
                "along_track_error_m": se - sr,
                "along_track_error_pct_of_lap": 100.0 * (se - sr) / lap,
                "ref_along_m": sr,
                "est_along_m": se,
            }
        )
        k += 1
    return rows


def along_track_error_at_distance_laps(
    est_xy: ArrayLike, dist_m: ArrayLike, centreline: Polyline
) -> list[dict[str, float | int]]:
    """Along-track error per lap without a reference path, from distance travelled.

    ``dist_m`` is a distance travelled at each estimate sample (non-decreasing, e.g. the odometer
    ∫u dt from :func:`pipeline.core.metrics.distance_travelled`). Lap k ends when dist_m − dist_m[0]
    reaches k·lap (linear interpolation between samples); the error is the estimate's along-track
    advance on the centreline, S_est − S_est[0] (unwrapped, as in
    :func:`along_track_error_at_laps`), interpolated to that point, minus k·lap. Positive means the
    path has advanced further along the centreline than the distance travelled says.

    Caveat: when ``dist_m`` is integrated from the same speed the path was dead-reckoned from, a
    speed-scale error cancels and the metric measures only path shape (cutting corners or wandering
    inside the block makes it positive, wide lines and cross-track wander negative); with an
    independent distance (truth or a second odometer) it also measures scale error.

    Returns one dict per completed lap: ``lap``, ``index`` (first sample at or after the lap end),
    ``along_track_error_m``, ``along_track_error_pct_of_lap``, ``est_along_m`` (advance).
    """
    est = as_xy(est_xy, "est_xy")
    dist = np.asarray(dist_m, dtype=np.float64)
    if dist.shape != (est.shape[0],):
        raise ValueError(f"dist_m must have shape ({est.shape[0]},), got {dist.shape}")
    if np.any(np.diff(dist) < 0):
        raise ValueError("dist_m must be non-decreasing")
    lap = centreline.length_m()
    _, s = centreline.cross_track_error(est[:, 0], est[:, 1])
    if centreline.closed:
        s = unwrap_along_track(s, lap)
    adv, d = s - s[0], dist - dist[0]
    rows: list[dict[str, float | int]] = []
    k = 1
    while d[-1] >= k * lap:
        i = int(np.searchsorted(d, k * lap, side="left"))
        a = float(np.interp(k * lap, d[max(i - 1, 0) : i + 1], adv[max(i - 1, 0) : i + 1]))
        rows.append(
            {
                "lap": k,
                "index": i,
                "along_track_error_m": a - k * lap,
                "along_track_error_pct_of_lap": 100.0 * (a - k * lap) / lap,
                "est_along_m": a,
            }
        )
        k += 1
    return rows


# --------------------------------------------------------------------------------------------
# 5. Corner cutting
# --------------------------------------------------------------------------------------------


def _stations(centreline: Polyline) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Vertices with the closing vertex appended (closed lines) and their along-track stations."""
    p = np.asarray(centreline.points, dtype=np.float64)
    if centreline.closed:
        p = np.vstack([p, p[:1]])
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    return p, s, float(s[-1])


def _point_at(p: NDArray, s: NDArray, lap: float, closed: bool, q: NDArray) -> NDArray:
    """Centreline points at (unwrapped) stations ``q``."""
    q = np.asarray(q, dtype=np.float64)
    qq = np.mod(q, lap) if closed else q
    return np.stack([np.interp(qq, s, p[:, 0]), np.interp(qq, s, p[:, 1])], axis=-1)


def _centreline_piece(
    p: NDArray, s: NDArray, lap: float, closed: bool, lo: float, hi: float
) -> NDArray:
    """Centreline vertices from station ``lo`` to ``hi`` (unwrapped), ends interpolated."""
    if closed:
        m0, m1 = int(np.floor(lo / lap)), int(np.floor(hi / lap))
        st = np.concatenate([s[:-1] + m * lap for m in range(m0, m1 + 1)])
        pts = np.vstack([p[:-1]] * (m1 - m0 + 1))
    else:
        st, pts = s, p
    inner = (st > lo) & (st < hi)
    ends = _point_at(p, s, lap, closed, np.array([lo, hi]))
    return np.vstack([ends[:1], pts[inner], ends[1:]])


def _shoelace_ned(poly: NDArray) -> float:
    """½ Σ (xᵢyᵢ₊₁ − xᵢ₊₁yᵢ) of a closed polygon in (x north, y east): positive when clockwise."""
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _corner_pass(
    est: np.ndarray,
    big_s: np.ndarray,
    xte: np.ndarray,
    line: tuple,
    c: int,
    centre: float,
    radius_m: float,
    turn: float,
) -> dict[str, float | int | str] | None:
    """One pass of the path through corner ``c``'s window around station ``centre``: the
    signed area between path and centreline from gate to gate (shoelace), or None when the
    run starts or ends inside the window. ``line`` is the centreline's (points, stations, lap
    length, closed)."""
    p, st, lap, closed = line
    lo, hi = centre - radius_m, centre + radius_m
    above_lo = big_s >= lo
    if not above_lo.any():
        return None
    i0 = int(np.argmax(above_lo))
    if i0 == 0:
        return None  # the run starts inside (or past) the window
    above_hi = big_s[i0:] > hi
    if not above_hi.any():
        return None  # the run ends inside the window
    i1 = i0 + int(np.argmax(above_hi))
    fa = (lo - big_s[i0 - 1]) / (big_s[i0] - big_s[i0 - 1])
    fb = (hi - big_s[i1 - 1]) / (big_s[i1] - big_s[i1 - 1])
    a = est[i0 - 1] + fa * (est[i0] - est[i0 - 1])
    b = est[i1 - 1] + fb * (est[i1] - est[i1 - 1])
    path = np.vstack([a, est[i0:i1], b])
    poly = np.vstack([_centreline_piece(p, st, lap, closed, lo, hi), path[::-1]])
    right_area = _shoelace_ned(poly)
    w = xte[i0:i1]
    return {
        "corner": c,
        "lap": int(np.floor((centre - big_s[0]) / lap)) if closed else 0,
        "turn": "right" if turn > 0 else "left",
        "area_m2": turn * right_area,
        "peak_cut_m": float(np.max(turn * w)) if w.size else float("nan"),
        "peak_xte_m": float(w[np.argmax(np.abs(w))]) if w.size else float("nan"),
        "i_start": i0,
        "i_end": i1,
    }


def corner_cutting(
    est_xy: ArrayLike,
    centreline: Polyline,
    corners_xy: ArrayLike,
    radius_m: float,
    *,
    t_ns: ArrayLike | None = None,
) -> list[dict[str, float | int | str]]:
    """Signed area between the path and the centreline at every pass through every corner.

    ``centreline`` is in the direction of travel; ``corners_xy`` (k, 2) are the corner vertices
    (e.g. :meth:`RoundedRectangle.corners`; for a filleted centreline the sharp vertex projects to
    the middle of the arc). Each corner's station s_c is the along-track coordinate of the
    vertex's foot point, and its window is the stretch of centreline s ∈ [s_c − r, s_c + r],
    r = ``radius_m``, bounded by the two **gates**: the centreline normals at s_c ± r. For a
    closed centreline the window recurs every lap, s_c + m·lap.

    The path's along-track coordinate S (foot points, unwrapped across the seam) enters a pass
    at its first up-crossing of s_c − r and leaves at its next up-crossing of s_c + r; the crossing
    points A and B are interpolated linearly between samples (exactly on the gates whenever the
    gates lie on straight sides and the neighbouring samples project onto them). The area is the
    **exact** signed area of the polygon: centreline from s_c − r to s_c + r, then B, the path
    backwards to A, and back along the entry gate — by the shoelace formula, positive when the path
    lies right of the centreline. It equals ∫ XTE ds for a path close to a straight centreline,
    but ∫ XTE ds over foot points is ill-posed inside a sharp corner, where the nearest-segment
    foot jumps across the bisector: for a chord cutting a sharp 90° corner by d (true area d²/2)
    it gives d²/4 leaving the jump out, and ≈ 3d²/4 with a trapezoid across it.

    The sign is then made turn-relative: ``area_m2`` and ``peak_cut_m`` are positive when the path
    is on the **inside** of the turn (cutting the corner), for right (clockwise) and left turns
    alike; the turn sense is the sign of the cross product of the chords s_c − r → s_c → s_c + r.

    Returns one dict per complete pass, in order of time: ``corner`` (index into ``corners_xy``),
    ``lap`` (whole laps of S from the path's start when the corner station is reached), ``turn``
    (``"right"``/``"left"``), ``area_m2``, ``peak_cut_m`` (largest inward XTE in the window, may be
    negative), ``peak_xte_m`` (the right-positive XTE of largest magnitude), ``i_start``/``i_end``
    (sample slice inside the window), and ``t_start_ns``/``t_end_ns`` when ``t_ns`` is given.
    Passes the run starts or ends inside of are not reported.
    """
    est = as_xy(est_xy, "est_xy")
    if not radius_m > 0:
        raise ValueError(f"radius_m must be positive, got {radius_m}")
    corners = np.atleast_2d(np.asarray(corners_xy, dtype=np.float64))
    if corners.ndim != 2 or corners.shape[1] != 2:
        raise ValueError(f"corners_xy must have shape (k, 2), got {corners.shape}")
    t = None if t_ns is None else np.asarray(t_ns, dtype=np.int64)
    if t is not None and t.shape != (est.shape[0],):
        raise ValueError(f"t_ns has shape {t.shape} but est_xy has {est.shape[0]} samples")
    if not np.isfinite(est).all():
        raise ValueError("corner_cutting: est_xy contains NaN or inf")
    p, st, lap = _stations(centreline)
    closed = centreline.closed
    if closed and 2 * radius_m >= lap:
        raise ValueError(f"radius_m {radius_m} is too large for a lap of {lap:.1f} m")
    xte, s = centreline.cross_track_error(est[:, 0], est[:, 1])
    big_s = unwrap_along_track(s, lap) if closed else s
    _, s_corner = centreline.cross_track_error(corners[:, 0], corners[:, 1])

    rows: list[dict[str, float | int | str]] = []
    for c, sc in enumerate(s_corner):
        pc = _point_at(p, st, lap, closed, np.array([sc - radius_m, sc, sc + radius_m]))
        d_in, d_out = pc[1] - pc[0], pc[2] - pc[1]
        turn = 1.0 if d_in[0] * d_out[1] - d_in[1] * d_out[0] >= 0 else -1.0
        if closed:
            m_range = range(
                int(np.floor((big_s.min() - sc) / lap)), int(np.ceil((big_s.max() - sc) / lap)) + 1
            )
        else:
            m_range = range(1)
        for m in m_range:
            row = _corner_pass(
                est, big_s, xte, (p, st, lap, closed), c, sc + m * lap, radius_m, turn
            )
            if row is not None:
                if t is not None:
                    row["t_start_ns"], row["t_end_ns"] = (
                        int(t[row["i_start"]]),
                        int(t[row["i_end"] - 1]),
                    )
                rows.append(row)
    rows.sort(key=lambda r: (int(r["i_start"]), int(r["corner"])))
    return rows
