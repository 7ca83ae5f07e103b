"""Overlapping Allan deviation and IEEE Std 952 read-outs (IEEE Std 952-1997).

For a rate signal x sampled at f_s (gyro rad/s, or accelerometer m/s²), with θ_k = Σ x/f_s the
integrated signal, the overlapping Allan variance at τ = mΔt is

    σ²(τ) = 1 / (2τ²(N − 2m)) · Σ_{k=0}^{N−2m−1} (θ_{k+2m} − 2θ_{k+m} + θ_k)²

(IEEE Std 952-1997 Annex C; N + 1 values of θ). Noise signatures on a log-log plot:

==============================  =====  ====================================================
term                            slope  read-out
==============================  =====  ====================================================
quantisation                    −1     σ = √3·Q/τ
angle / velocity random walk    −½     N = σ(τ = 1 s)
bias instability (flicker)       0     B = σ_min / 0.664   (σ = B·√(2 ln 2/π))
rate random walk                +½     K = σ(τ = 3 s)      (σ = K·√(τ/3))
rate ramp                       +1     R = √2·σ(τ = √2 s)
==============================  =====  ====================================================

The helpers fit the asymptote of the stated slope over a τ range (least squares in log σ with the
slope fixed) and read it at the IEEE τ, which is more robust than reading one point of the curve.
A first-order Gauss–Markov bias (:mod:`pipeline.sim.imu_sensor`) has no flat floor; its curve has a
zero-slope *peak* of 0.6183·σ_GM at τ ≈ 1.89 τ_c, which :func:`bias_instability` also finds.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BI_FACTOR",
    "allan_deviation",
    "angle_random_walk",
    "bias_instability",
    "default_taus",
    "local_slope",
    "rate_random_walk",
]

#: σ_A = BI_FACTOR · B at the flicker floor: √(2 ln 2 / π).
BI_FACTOR = float(np.sqrt(2 * np.log(2) / np.pi))  # 0.6643


def default_taus(n: int, fs: float, per_decade: int = 10) -> NDArray:
    """Log-spaced τ from 1/f_s to (n // 2)/f_s with integer cluster sizes."""
    m = np.unique(np.round(np.logspace(0, np.log10(max(n // 2, 1)), per_decade * 8)))
    return m.astype(np.int64) / fs


def allan_deviation(
    x: ArrayLike, fs: float, taus: ArrayLike | None = None
) -> tuple[NDArray, NDArray]:
    """Overlapping Allan deviation of ``x`` (n,) or (n, k) columns, sampled at ``fs`` Hz.

    ``taus`` are rounded to whole samples (m = round(τ f_s) ≥ 1); those with m > (n−1)/2 are
    dropped, duplicates merged. Returns ``(taus_used, adev)`` with adev shaped (len(taus),) or
    (len(taus), k). Vectorised: one pass of length N per τ.
    """
    a = np.asarray(x, dtype=np.float64)
    one_d = a.ndim == 1
    if one_d:
        a = a[:, None]
    n = a.shape[0]
    if taus is None:
        taus = default_taus(n, fs)
    m = np.unique(np.maximum(np.rint(np.asarray(taus, dtype=np.float64) * fs), 1).astype(np.int64))
    m = m[2 * m < n]
    # Subtracting the mean leaves σ(τ) unchanged and keeps the cumulative sum well conditioned.
    theta = np.zeros((n + 1, a.shape[1]))
    np.cumsum((a - a.mean(axis=0)) / fs, axis=0, out=theta[1:])
    out = np.empty((m.size, a.shape[1]))
    for i, mi in enumerate(m.tolist()):
        d = theta[2 * mi :] - 2.0 * theta[mi:-mi] + theta[: -2 * mi]
        tau = mi / fs
        out[i] = np.sqrt(np.einsum("ij,ij->j", d, d) / (2.0 * tau**2 * d.shape[0]))
    tau_used = m / fs
    return tau_used, (out[:, 0] if one_d else out)


def local_slope(taus: ArrayLike, adev: ArrayLike) -> NDArray:
    """d log σ / d log τ (centred differences on the given grid)."""
    return np.gradient(np.log(np.asarray(adev)), np.log(np.asarray(taus)), axis=0)


def _fit_fixed_slope(
    taus: NDArray, adev: NDArray, slope: float, tau_range: tuple[float, float], at: float
) -> float:
    t = np.asarray(taus, dtype=np.float64)
    s = np.asarray(adev, dtype=np.float64)
    sel = (t >= tau_range[0]) & (t <= tau_range[1])
    if not sel.any():
        raise ValueError(f"no τ in {tau_range}")
    # log σ = log C + slope·log(τ/at): C = σ at τ = at.
    return float(np.exp(np.mean(np.log(s[sel]) - slope * np.log(t[sel] / at))))


def angle_random_walk(
    taus: ArrayLike, adev: ArrayLike, tau_range: tuple[float, float] = (0.05, 1.0)
) -> float:
    """N [unit/√Hz = unit·√s]: the slope −½ asymptote fitted over ``tau_range``, read at τ = 1 s.

    Choose ``tau_range`` inside the −½ region (above quantisation, below the bias regime).
    Multiply a gyro N in rad/√s by 180/π·60 for °/√h.
    """
    return _fit_fixed_slope(np.asarray(taus), np.asarray(adev), -0.5, tau_range, 1.0)


def rate_random_walk(taus: ArrayLike, adev: ArrayLike, tau_range: tuple[float, float]) -> float:
    """K [unit/√s]: the slope +½ asymptote fitted over ``tau_range``, read at τ = 3 s."""
    return _fit_fixed_slope(np.asarray(taus), np.asarray(adev), 0.5, tau_range, 3.0)


def bias_instability(
    taus: ArrayLike,
    adev: ArrayLike,
    tau_range: tuple[float, float] | None = None,
    *,
    kind: str = "flat",
) -> tuple[float, float]:
    """``(B, τ_B)``: B = σ_flat / 0.664 at the flat part of the curve within ``tau_range``.

    ``kind="min"``: σ_flat = the minimum (IEEE 952 flicker floor). ``kind="flat"`` (default):
    the point of smallest |local slope| (log-log, smoothed over 3 points), which is the floor of a
    flicker curve and the peak of a Gauss–Markov hump; ``tau_range`` should then bracket only
    one such region.
    """
    t = np.asarray(taus, dtype=np.float64)
    s = np.asarray(adev, dtype=np.float64)
    sel = np.ones(t.size, bool) if tau_range is None else (t >= tau_range[0]) & (t <= tau_range[1])
    idx = np.flatnonzero(sel)
    if idx.size == 0:
        raise ValueError(f"no τ in {tau_range}")
    if kind == "min":
        k = idx[np.argmin(s[idx])]
    elif kind == "flat":
        sl = local_slope(t, s)
        sl = np.convolve(sl, np.ones(3) / 3, mode="same")
        k = idx[np.argmin(np.abs(sl[idx]))]
    else:
        raise ValueError("kind must be 'flat' or 'min'")
    return float(s[k] / BI_FACTOR), float(t[k])
