"""A λ(u, ω) correction table (the thesis's Section 6 future work), fitted where truth has roll.

Where a reference gives the true roll φ, each sample says which λ eq. 2 would have needed:
λ = g sin φ / (u ω). Binning those over (u, |ω|) gives a table; the Basic Algorithm then looks up
λ per sample instead of using one constant.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pipeline.frames import G


@dataclass(frozen=True)
class LambdaTable:
    """Median λ per (u, |ω|) bin; ``fallback`` (the median over all samples) fills empty bins."""

    u_edges: NDArray
    w_edges: NDArray
    values: NDArray  # (len(u_edges) − 1, len(w_edges) − 1), NaN where a bin had too few samples
    counts: NDArray
    fallback: float

    def lookup(self, u: NDArray, omega: NDArray) -> NDArray:
        """λ for every sample (the bin's median, or ``fallback`` outside the table)."""
        iu = np.searchsorted(self.u_edges, u, side="right") - 1
        iw = np.searchsorted(self.w_edges, np.abs(omega), side="right") - 1
        inside = (iu >= 0) & (iu < self.values.shape[0]) & (iw >= 0) & (iw < self.values.shape[1])
        lam = np.full(np.shape(u), self.fallback)
        v = self.values[iu[inside], iw[inside]]
        lam[inside] = np.where(np.isfinite(v), v, self.fallback)
        return lam


def lambda_needed(
    u: NDArray, omega: NDArray, phi_true: NDArray, *, min_sin_roll: float = 0.05
) -> NDArray:
    """Per-sample λ that makes eq. 2 return the true roll; NaN where the turn is too gentle."""
    c = u * omega / G
    lam = np.full(np.shape(u), np.nan)
    ok = (
        (np.abs(np.sin(phi_true)) >= min_sin_roll)
        & (np.abs(c) > 1e-3)
        & (np.sign(c) == np.sign(phi_true))
    )
    lam[ok] = np.sin(phi_true[ok]) / c[ok]
    return lam


def lambda_needed_yaw(
    u: NDArray, omega: NDArray, psi_dot_true: NDArray, *, min_rate: float = 0.15
) -> NDArray:
    """Per-sample λ that makes eqs. 2–3 return the true yaw rate (what the path depends on).

    ψ̇ = ω / cos φ needs cos φ = ω/ψ̇, so sin φ = √(1 − (ω/ψ̇)²) and λ = g sin φ / (uω); NaN where
    the turn is too gentle (|ψ̇| < ``min_rate``) or the ratio is not in (0, 1].
    """
    lam = np.full(np.shape(u), np.nan)
    ok = (np.abs(psi_dot_true) >= min_rate) & (np.abs(u * omega) > 1e-3)
    r = np.where(ok, omega / np.where(ok, psi_dot_true, 1.0), np.nan)
    ok &= (r > 0) & (r <= 1)
    s = np.sqrt(1.0 - r[ok] ** 2) * np.sign(omega[ok])
    lam[ok] = G * s / (u[ok] * omega[ok])
    return lam


def fit_lambda_table(
    u: NDArray,
    omega: NDArray,
    lam: NDArray,
    u_edges: NDArray,
    w_edges: NDArray,
    min_count: int = 50,
) -> LambdaTable:
    """Median of the finite ``lam`` samples per bin (bins with fewer than ``min_count`` stay NaN)."""
    ok = np.isfinite(lam)
    if not ok.any():
        raise ValueError(
            "no sample with enough roll to fit a λ table (is there a reference with roll?)"
        )
    u, w, lam = u[ok], np.abs(omega[ok]), lam[ok]
    iu = np.searchsorted(u_edges, u, side="right") - 1
    iw = np.searchsorted(w_edges, w, side="right") - 1
    shape = (len(u_edges) - 1, len(w_edges) - 1)
    values = np.full(shape, np.nan)
    counts = np.zeros(shape, int)
    for i in range(shape[0]):
        for j in range(shape[1]):
            m = (iu == i) & (iw == j)
            counts[i, j] = int(m.sum())
            if counts[i, j] >= min_count:
                values[i, j] = float(np.median(lam[m]))
    return LambdaTable(
        np.asarray(u_edges, float),
        np.asarray(w_edges, float),
        values,
        counts,
        float(np.median(lam)),
    )
