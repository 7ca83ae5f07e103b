"""λ sweeps of the Basic Algorithm: every λ of a grid in one vectorised pass, scoring included.

Rows of the (k, n) arrays are λ values; blocks of rows keep memory bounded on long logs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.metrics import xte_scores
from pipeline.core.navigate import Pose2D, integrate_position, integrate_yaw, yaw_rate_basic


def sweep_lambda(
    t_ns: NDArray[np.int64],
    u: NDArray,
    omega: NDArray,
    pose0: Pose2D,
    lambdas: NDArray,
    survey: RoundedRectangle,
    direction: str,
    dist: NDArray,
    lap_index: int | None,
    *,
    max_roll: float | None,
    max_elements: int = 4_000_000,
) -> dict[str, NDArray]:
    """Scores of the Basic Algorithm for each λ in ``lambdas`` (same keys as ``xte_scores``)."""
    lambdas = np.asarray(lambdas, dtype=np.float64)
    block = max(1, max_elements // max(1, len(t_ns)))
    parts = []
    for i in range(0, lambdas.size, block):
        lam = lambdas[i : i + block, None]
        _, psi_dot, _ = yaw_rate_basic(u[None, :], omega[None, :], lam, max_roll)
        psi = integrate_yaw(t_ns, psi_dot, pose0.psi)
        x, y = integrate_position(t_ns, np.broadcast_to(u, psi.shape), psi, pose0.x, pose0.y)
        xte = survey.cross_track_error(x, y, direction)
        parts.append(xte_scores(t_ns, xte, dist, survey.half_width_m, lap_index))
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
