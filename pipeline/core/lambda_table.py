"""A λ(u, ω) correction table (the thesis's Section 6 future work), fitted where truth has yaw.

The path depends on λ only through the yaw rate the Basic Algorithm integrates,
ψ̇ = ω / cos φ with sin φ = λuω/g (Kessler 2004, eqs. 2–3). So each (u, |ω|) bin's λ is the one
whose predicted ψ̇ best matches the true ψ̇ over the bin's samples (least squares) — not the median
of a per-sample λ = g sin φ/(uω), which blows up where uω is small and weights every sample
alike whatever its effect on the heading. Samples are selected where the turn is hard enough for
λ to matter (|uω/g| ≥ ``min_c``), a bin needs ``min_count`` samples, and the fallback is the
constant λ fitted to the same target on the same samples, so a table and a constant can be
compared on equal terms.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pipeline.frames import G

#: Search range of a fitted λ (eq. 2 has λ = 1 for a knife-edge tyre; real ones lie near it).
LAMBDA_BOUNDS = (0.3, 3.0)


@dataclass(frozen=True)
class LambdaTable:
    """λ per (u, |ω|) bin; ``fallback`` (the constant fit on the same samples) fills the rest."""

    u_edges: NDArray
    w_edges: NDArray
    values: NDArray  # (len(u_edges) − 1, len(w_edges) − 1), NaN where a bin had too few samples
    counts: NDArray
    fallback: float

    def lookup(self, u: NDArray, omega: NDArray) -> NDArray:
        """λ for every sample (its bin's value, or ``fallback`` for an empty bin or outside)."""
        u = np.asarray(u, float)
        iu = np.searchsorted(self.u_edges, u, side="right") - 1
        iw = np.searchsorted(self.w_edges, np.abs(omega), side="right") - 1
        inside = (iu >= 0) & (iu < self.values.shape[0]) & (iw >= 0) & (iw < self.values.shape[1])
        lam = np.full(u.shape, self.fallback)
        v = self.values[iu[inside], iw[inside]]
        lam[inside] = np.where(np.isfinite(v), v, self.fallback)
        return lam


def predicted_yaw_rate(
    lam: float | NDArray, u: NDArray, omega: NDArray, max_roll: float | None = None
) -> NDArray:
    """ψ̇ = ω / cos φ, sin φ = λuω/g (eqs. 2–3), sin φ clipped at ±sin(max_roll) as navigate does."""
    s2 = (np.asarray(lam) * u * omega / G) ** 2
    s2 = np.minimum(s2, np.sin(max_roll) ** 2 if max_roll is not None else 1.0 - 1e-12)
    return omega / np.sqrt(1.0 - s2)


def turning(u: NDArray, omega: NDArray, min_c: float) -> NDArray:
    """Samples where |uω/g| ≥ ``min_c``: where λ changes the heading rate measurably.

    At c = uω/g the yaw rate's sensitivity to λ is ω·λc²/(1 − λ²c²)^{3/2}, about ωc²: a
    straight (c → 0) tells nothing about λ, whatever roll the truth shows there.
    """
    return np.abs(u * omega / G) >= min_c


def fit_lambda_yaw(
    u: NDArray,
    omega: NDArray,
    psi_dot: NDArray,
    *,
    max_roll: float | None = None,
    bounds: tuple[float, float] = LAMBDA_BOUNDS,
) -> float:
    """The constant λ minimising Σ (ψ̇_pred(λ) − ψ̇_true)² over the given samples.

    A coarse grid first, then a bounded Brent search around its best point, so a second local
    minimum of the sum of squares cannot capture the search.
    """
    if np.size(u) == 0:
        raise ValueError("fit_lambda_yaw: no sample to fit")

    def sse(lam: float) -> float:
        return float(np.sum((predicted_yaw_rate(lam, u, omega, max_roll) - psi_dot) ** 2))

    grid = np.linspace(*bounds, 55)
    k = int(np.argmin([sse(g) for g in grid]))
    lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    from scipy.optimize import minimize_scalar  # here: scipy.optimize costs ~0.5 s to import

    res = minimize_scalar(sse, bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
    return float(res.x)


def fit_lambda_table(
    u: NDArray,
    omega: NDArray,
    psi_dot: NDArray,
    u_edges: NDArray,
    w_edges: NDArray,
    *,
    min_count: int = 300,
    min_c: float = 0.05,
    max_roll: float | None = None,
) -> LambdaTable:
    """Per (u, |ω|) bin the λ that best matches the true yaw rate (:func:`fit_lambda_yaw`).

    Only turning samples (:func:`turning`) count; a bin with fewer than ``min_count`` of them,
    or whose best λ lies on the edge of :data:`LAMBDA_BOUNDS`, stays NaN and looks up the
    fallback, the constant fitted to all turning samples.
    """
    u, omega, psi_dot = (np.asarray(a, float) for a in (u, omega, psi_dot))
    ok = turning(u, omega, min_c) & np.isfinite(psi_dot)
    if ok.sum() < min_count:
        raise ValueError(
            f"only {int(ok.sum())} samples with |uω/g| >= {min_c} (need {min_count}): "
            "no λ table (are there turns, and a reference with yaw?)"
        )
    u, omega, psi_dot = u[ok], omega[ok], psi_dot[ok]
    fallback = fit_lambda_yaw(u, omega, psi_dot, max_roll=max_roll)
    iu = np.searchsorted(u_edges, u, side="right") - 1
    iw = np.searchsorted(w_edges, np.abs(omega), side="right") - 1
    shape = (len(u_edges) - 1, len(w_edges) - 1)
    values = np.full(shape, np.nan)
    counts = np.zeros(shape, int)
    for i in range(shape[0]):
        for j in range(shape[1]):
            m = (iu == i) & (iw == j)
            counts[i, j] = int(m.sum())
            if counts[i, j] >= min_count:
                v = fit_lambda_yaw(u[m], omega[m], psi_dot[m], max_roll=max_roll)
                # An optimum on the search bound is a bound, not a fit: use the constant there.
                lo, hi = LAMBDA_BOUNDS
                values[i, j] = v if lo + 1e-4 < v < hi - 1e-4 else np.nan
    return LambdaTable(
        np.asarray(u_edges, float), np.asarray(w_edges, float), values, counts, fallback
    )
