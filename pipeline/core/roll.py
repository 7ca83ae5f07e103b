"""Roll models φ(u, ω): roll from forward speed and the frame-fixed yaw gyro.

Only the point-mass pendulum of eq. 2 / C.3 lives here for now; the other models of Appendix C
follow the same signature.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pipeline.frames import G


class RollDomainError(ValueError):
    """λuω/g reached ±1: the pendulum model has no real roll angle there."""


def roll_pendulum(
    u: NDArray,
    omega: NDArray,
    lam: float | NDArray = 1.0,
    *,
    g: float = G,
    max_roll: float | None = None,
) -> tuple[NDArray, int]:
    """Roll of the inverted point-mass pendulum, sin φ = λuω/g (eq. 2, C.3).

    ``lam`` may be a scalar or an array broadcasting against ``u`` (a λ sweep passes shape (k, 1)).
    With ``max_roll`` None, |λuω/g| ≥ 1 raises :class:`RollDomainError` naming the first sample;
    otherwise sin φ is clipped to ±sin(max_roll) and the number of clipped samples is returned.
    Returns (φ, n_clipped).
    """
    s = np.asarray(lam) * np.asarray(u) * np.asarray(omega) / g
    if max_roll is None:
        bad = np.flatnonzero(np.abs(s) >= 1.0)
        if bad.size:
            i = int(bad[0])
            raise RollDomainError(
                f"λuω/g = {s.flat[i]:.3f} at sample {i}: |λuω/g| must stay below 1 for eq. 2"
            )
        return np.arcsin(s), 0
    lim = np.sin(max_roll)
    n_clipped = int(np.count_nonzero(np.abs(s) > lim))
    return np.arcsin(np.clip(s, -lim, lim)), n_clipped
