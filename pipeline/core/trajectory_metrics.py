"""Trajectory metrics of a planar path against a reference path (a reference trajectory, e.g.
GNSS or the simulator's truth). Metrics against the surveyed centreline are in
:mod:`pipeline.core.metrics`.

Conventions are those of :mod:`pipeline`: positions are (x north, y east) in metres in the NED
navigation frame, yaw ψ is measured from north towards east (clockwise seen from above), time is
int64 nanoseconds on one clock, angles are radians unless a key says ``deg``.

Metrics:

* :func:`align_se2` — least-squares rigid 2-D alignment, Umeyama (1991) without scale.
* :func:`ate` — absolute trajectory error after a stated alignment (none / origin / SE(2)).
* :func:`drift_percent` — KITTI-odometry-style relative error over sub-paths of fixed length,
  in % of distance and deg/100 m (Geiger et al., KITTI devkit ``evaluate_odometry.cpp``).
* :func:`roll_rms_error` — RMS roll error against a reference roll signal.

Everything here is a pure function of arrays; no file I/O. evo (GPL-3.0) is deliberately not used;
the Umeyama alignment is re-implemented from the paper.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.core.geometry import as_xy

Alignment = Literal["none", "origin", "se2"]


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def _rot(yaw: NDArray | float) -> NDArray[np.float64]:
    """R(ψ) acting on (x north, y east) column vectors: rotates north towards east by ψ."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _wrap(a: NDArray) -> NDArray:
    """Wrap angles to [−π, π)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def interpolate_reference(
    t_ns: ArrayLike, ref_t_ns: ArrayLike, ref_values: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Reference values linearly interpolated in time at the estimate's stamps ``t_ns``.

    ``ref_values`` is (m,) or (m, k) sampled at the strictly increasing ``ref_t_ns``. Returns the
    interpolated values (n,) or (n, k) and the boolean mask of estimate stamps inside the
    reference's time span [ref_t_ns[0], ref_t_ns[-1]]; outside it the values are NaN (never
    extrapolated). Times are differenced in int64 before conversion to float, so nanosecond
    stamps keep full precision.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    rt = np.asarray(ref_t_ns, dtype=np.int64)
    rv = np.asarray(ref_values, dtype=np.float64)
    if rt.ndim != 1 or rt.size < 2:
        raise ValueError("reference time stamps must be a 1-D array of at least 2 samples")
    if rv.shape[0] != rt.size:
        raise ValueError(f"reference has {rt.size} stamps but {rv.shape[0]} values")
    if np.any(np.diff(rt) <= 0):
        raise ValueError("reference time stamps must be strictly increasing")
    tf = (t - rt[0]).astype(np.float64)
    rtf = (rt - rt[0]).astype(np.float64)
    inside = (t >= rt[0]) & (t <= rt[-1])
    if rv.ndim == 1:
        out = np.interp(tf, rtf, rv)
    else:
        out = np.column_stack([np.interp(tf, rtf, rv[:, k]) for k in range(rv.shape[1])])
    out[~inside] = np.nan
    return out, inside


def heading_from_path(xy: ArrayLike) -> NDArray[np.float64]:
    """Heading ψ [rad] of a sampled path from its tangent (central differences), unwrapped.

    ψ = atan2(Δy_east, Δx_north). Where the path does not move (a stationary sample) the heading
    is undefined and is carried over from the nearest moving sample (forward, then backward).
    """
    p = as_xy(xy, "xy")
    if p.shape[0] < 2:
        raise ValueError("heading_from_path needs at least 2 samples")
    g = np.gradient(p, axis=0)
    norm = np.hypot(g[:, 0], g[:, 1])
    scale = max(float(np.max(np.abs(p))), 1.0)
    valid = norm > 1e-12 * scale
    if not valid.any():
        raise ValueError("heading_from_path: the path never moves")
    idx = np.where(valid, np.arange(p.shape[0]), -1)
    idx = np.maximum.accumulate(idx)  # forward fill
    first = int(np.argmax(valid))
    idx[idx < 0] = first  # backward fill at the start
    psi = np.arctan2(g[idx, 1], g[idx, 0])
    return np.unwrap(psi)


# --------------------------------------------------------------------------------------------
# 1. Rigid 2-D alignment (Umeyama 1991, no scale)
# --------------------------------------------------------------------------------------------


def align_se2(
    est_xy: ArrayLike, ref_xy: ArrayLike, mask: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Least-squares rigid alignment of ``est_xy`` onto ``ref_xy`` (ordered correspondences).

    Finds the proper rotation R (det R = +1) and translation t minimising
    Σᵢ ‖refᵢ − (R estᵢ + t)‖² over the samples selected by ``mask`` (boolean (n,), default all),
    following S. Umeyama, "Least-squares estimation of transformation parameters between two point
    patterns", IEEE TPAMI 13(4):376–380, 1991, with the scale fixed at 1 (Kabsch/Umeyama):
    Σ = (1/n) Σᵢ (refᵢ − μ_ref)(estᵢ − μ_est)ᵀ = U D Vᵀ, S = diag(1, det U · det V) (the
    reflection guard, Umeyama eq. 39/43), R = U S Vᵀ, t = μ_ref − R μ_est.

    Returns ``(R, t, yaw_rad)``: apply as ``est_xy @ R.T + t``. ``yaw_rad`` = atan2(R₂₁, R₁₁) is
    the rotation applied to the estimate, positive from north towards east (clockwise seen from
    above, the sense of ψ), in (−π, π].

    Degenerate-case rule. In 2-D the rotation is unique if and only if the maximum of the
    correlation tr(D S) = σ₁ + det(UV)·σ₂ is positive. That holds for any two or more distinct
    points, including all-collinear points (a straight segment fixes the rotation through the
    ordering of the correspondences, Umeyama's rank(Σ) ≥ m − 1 condition), and fails only when the
    masked estimate or reference collapses to a single point, or in the non-generic case where
    every rotation fits equally well. Both raise ``ValueError``; so do non-finite masked samples.
    """
    est = as_xy(est_xy, "est_xy")
    ref = as_xy(ref_xy, "ref_xy")
    if est.shape != ref.shape:
        raise ValueError(f"est_xy {est.shape} and ref_xy {ref.shape} must have the same shape")
    m = np.ones(est.shape[0], bool) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != (est.shape[0],):
        raise ValueError(f"mask must have shape ({est.shape[0]},), got {m.shape}")
    e, r = est[m], ref[m]
    if not (np.isfinite(e).all() and np.isfinite(r).all()):
        raise ValueError("align_se2: masked samples contain NaN or inf")
    if e.shape[0] < 2:
        raise ValueError(f"align_se2: need at least 2 masked samples, got {e.shape[0]}")
    mu_e, mu_r = e.mean(axis=0), r.mean(axis=0)
    ec, rc = e - mu_e, r - mu_r
    scale = float(np.sqrt((ec**2).sum() * (rc**2).sum()))  # Cauchy–Schwarz bound of tr(D S)·n
    tiny = 1e-12 * max(1.0, float(np.abs(e).max()), float(np.abs(r).max())) ** 2 * e.shape[0]
    if scale <= tiny:
        raise ValueError(
            "align_se2: degenerate — the masked estimate or reference has fewer than 2 distinct "
            "points, so the rotation is undetermined"
        )
    cov = rc.T @ ec / e.shape[0]
    u, d, vt = np.linalg.svd(cov)
    sgn = 1.0 if np.linalg.det(u) * np.linalg.det(vt) >= 0 else -1.0
    if d[0] + sgn * d[1] <= 1e-12 * scale / e.shape[0]:
        raise ValueError(
            "align_se2: degenerate — every rotation fits the masked samples equally well"
        )
    rot = u @ np.diag([1.0, sgn]) @ vt
    t = mu_r - rot @ mu_e
    return rot, t, float(np.arctan2(rot[1, 0], rot[0, 0]))


# --------------------------------------------------------------------------------------------
# 2. Absolute trajectory error
# --------------------------------------------------------------------------------------------


def ate(
    t_ns: ArrayLike,
    est_xy: ArrayLike,
    ref_t_ns: ArrayLike,
    ref_xy: ArrayLike,
    *,
    alignment: Alignment = "none",
    align_seconds: float | None = None,
) -> dict[str, float | int | str | NDArray | None]:
    """Absolute trajectory error (ATE) of the 2-D position after a stated alignment.

    The reference is linearly interpolated in time to the **estimate's** stamps (see
    :func:`interpolate_reference`); estimate samples outside the reference's time span, or with
    non-finite positions, are left out. Then, on the remaining ("common") samples:

    ``alignment="none"``
        error = est − ref as given (both in the same nav frame).
    ``alignment="origin"``
        the estimate is translated so its first common sample coincides with the reference there
        (position only: a path carries no orientation of its own here; 1 pose used).
    ``alignment="se2"``
        the estimate is rotated and translated by :func:`align_se2` fitted on the common samples
        within ``align_seconds`` of the first common stamp (all common samples when ``None``).

    Returns ``rmse_m, mean_m, median_m, std_m, max_m, final_m`` of ‖est′ − ref‖, ``n_poses``
    (samples evaluated), ``alignment``, ``align_seconds``, ``align_n_poses`` (poses the alignment
    used: 0, 1 or the SE(2) fit count), ``align_yaw_rad`` and ``align_t_m`` (the transform applied
    to the estimate), and ``interpolation`` naming what was interpolated.
    """
    est = as_xy(est_xy, "est_xy")
    t = np.asarray(t_ns, dtype=np.int64)
    if t.shape != (est.shape[0],):
        raise ValueError(f"t_ns has shape {t.shape} but est_xy has {est.shape[0]} samples")
    if alignment not in ("none", "origin", "se2"):
        raise ValueError(f"alignment must be 'none', 'origin' or 'se2', got {alignment!r}")
    if align_seconds is not None and not align_seconds > 0:
        raise ValueError(f"align_seconds must be positive or None, got {align_seconds}")
    ref_i, inside = interpolate_reference(t, ref_t_ns, as_xy(ref_xy, "ref_xy"))
    common = inside & np.isfinite(est).all(axis=1)
    if not common.any():
        raise ValueError("ate: no estimate sample lies within the reference's time span")
    tc, e, r = t[common], est[common], ref_i[common]
    rot, trans, yaw, n_align = np.eye(2), np.zeros(2), 0.0, 0
    if alignment == "origin":
        trans, n_align = r[0] - e[0], 1
    elif alignment == "se2":
        fit = (
            np.ones(tc.size, bool)
            if align_seconds is None
            else (tc - tc[0]) <= round(align_seconds * 1e9)
        )
        rot, trans, yaw = align_se2(e, r, fit)
        n_align = int(fit.sum())
    err = np.hypot(*(e @ rot.T + trans - r).T)
    return {
        "rmse_m": float(np.sqrt(np.mean(err**2))),
        "mean_m": float(err.mean()),
        "median_m": float(np.median(err)),
        "std_m": float(err.std()),
        "max_m": float(err.max()),
        "final_m": float(err[-1]),
        "n_poses": int(err.size),
        "alignment": alignment,
        "align_seconds": align_seconds if alignment == "se2" else None,
        "align_n_poses": n_align,
        "align_yaw_rad": float(yaw),
        "align_t_m": trans.copy(),
        "interpolation": "reference linearly interpolated in time to the estimate's stamps",
    }


# --------------------------------------------------------------------------------------------
# 3. KITTI-style segment drift
# --------------------------------------------------------------------------------------------


def drift_percent(
    est_xy: ArrayLike,
    ref_xy: ArrayLike,
    dist_ref: ArrayLike | None = None,
    segment_lengths_m: tuple[float, ...] = (100.0, 200.0, 400.0),
    step: int = 10,
    *,
    est_yaw: ArrayLike | None = None,
    ref_yaw: ArrayLike | None = None,
) -> dict[float, dict[str, float | int]]:
    """Relative (drift) error over sub-paths of fixed length, in the KITTI odometry convention.

    ``est_xy`` and ``ref_xy`` are time-synchronised (same sample index = same time); ``dist_ref``
    is the distance travelled along the reference at each sample (non-decreasing; default: the
    cumulative chord length of ``ref_xy``). Poses are 2-D (x, y, ψ); ψ is ``est_yaw``/``ref_yaw``
    when given, else the path tangent (:func:`heading_from_path`).

    For every start index i = 0, step, 2·step, … and every length L, the end index j is the first
    sample with dist_ref[j] ≥ dist_ref[i] + L (sub-paths running past the end are skipped). With
    T = (R(ψ), p), the error pose is E = (T_ref,i⁻¹ T_ref,j)⁻¹ (T_est,i⁻¹ T_est,j), so

    * translation error = ‖R(ψ_est,i)ᵀ(p_est,j − p_est,i) − R(ψ_ref,i)ᵀ(p_ref,j − p_ref,i)‖,
    * rotation error = |wrap((ψ_est,j − ψ_est,i) − (ψ_ref,j − ψ_ref,i))|,

    each divided by the sub-path's reference length dist_ref[j] − dist_ref[i] and averaged over
    start indices. This follows the KITTI devkit (``evaluate_odometry.cpp``) except that the devkit
    divides by the nominal L; dividing by the actual length removes the O(sample spacing / L) bias.

    Returns ``{L: {"translation_pct", "rotation_deg_per_100m", "n_segments"}}`` (NaN and 0 when no
    sub-path of that length fits). Note that for a curved reference, an estimate scaled by (1 + k)
    scores k · chord/length, not k: the metric compares displacements, not path lengths.
    """
    est = as_xy(est_xy, "est_xy")
    ref = as_xy(ref_xy, "ref_xy")
    if est.shape != ref.shape:
        raise ValueError(f"est_xy {est.shape} and ref_xy {ref.shape} must have the same shape")
    if step < 1:
        raise ValueError(f"step must be ≥ 1, got {step}")
    n = ref.shape[0]
    if dist_ref is None:
        dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref, axis=0).T))])
    else:
        dist = np.asarray(dist_ref, dtype=np.float64)
        if dist.shape != (n,):
            raise ValueError(f"dist_ref must have shape ({n},), got {dist.shape}")
        if np.any(np.diff(dist) < 0):
            raise ValueError("dist_ref must be non-decreasing")
    pe = heading_from_path(est) if est_yaw is None else np.asarray(est_yaw, dtype=np.float64)
    pr = heading_from_path(ref) if ref_yaw is None else np.asarray(ref_yaw, dtype=np.float64)
    if pe.shape != (n,) or pr.shape != (n,):
        raise ValueError(f"est_yaw and ref_yaw must have shape ({n},)")
    first = np.arange(0, n, step)
    out: dict[float, dict[str, float | int]] = {}
    for length in segment_lengths_m:
        if not length > 0:
            raise ValueError(f"segment lengths must be positive, got {length}")
        last = np.searchsorted(dist, dist[first] + length, side="left")
        ok = last < n
        i, j = first[ok], last[ok]
        seg = dist[j] - dist[i]
        if i.size == 0:
            out[float(length)] = {
                "translation_pct": float("nan"),
                "rotation_deg_per_100m": float("nan"),
                "n_segments": 0,
            }
            continue

        def rel(p: NDArray, psi: NDArray, i: NDArray = i, j: NDArray = j) -> NDArray:
            d = p[j] - p[i]
            c, s = np.cos(psi[i]), np.sin(psi[i])
            return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])

        t_err = np.hypot(*(rel(est, pe) - rel(ref, pr)).T)
        r_err = np.abs(_wrap((pe[j] - pe[i]) - (pr[j] - pr[i])))
        out[float(length)] = {
            "translation_pct": float(np.mean(t_err / seg) * 100.0),
            "rotation_deg_per_100m": float(np.mean(np.degrees(r_err) / seg) * 100.0),
            "n_segments": int(i.size),
        }
    return out


# --------------------------------------------------------------------------------------------
# 4. Roll
# --------------------------------------------------------------------------------------------


def roll_rms_error(
    t_ns: ArrayLike, phi_est: ArrayLike, ref_t_ns: ArrayLike, phi_ref: ArrayLike
) -> float:
    """RMS roll error [rad] of ``phi_est`` against ``phi_ref`` (roll φ, positive right side down).

    The reference roll is linearly interpolated in time to the estimate's stamps; estimate samples
    outside the reference's span or non-finite are left out. The difference φ_est − φ_ref is
    wrapped to [−π, π) before squaring.
    """
    phi = np.asarray(phi_est, dtype=np.float64)
    t = np.asarray(t_ns, dtype=np.int64)
    if phi.shape != t.shape or phi.ndim != 1:
        raise ValueError(f"t_ns {t.shape} and phi_est {phi.shape} must be 1-D of equal length")
    ref, inside = interpolate_reference(t, ref_t_ns, phi_ref)
    ok = inside & np.isfinite(phi)
    if not ok.any():
        raise ValueError("roll_rms_error: no estimate sample lies within the reference's span")
    return float(np.sqrt(np.mean(_wrap(phi[ok] - ref[ok]) ** 2)))
