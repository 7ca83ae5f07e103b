"""λ sweeps of the Basic Algorithm: every λ of a grid in one vectorised pass, scoring included.

The sweep works on (λ block × time chunk) tiles small enough to stay in cache, carrying the yaw
and position integrals from one chunk to the next, and accumulates the scores as it goes. It
evaluates exactly the equations of :func:`pipeline.core.navigate.navigate_basic` (eqs. 1–3 and
the arc-step position integral) with two shortcuts that change nothing at the metre level:

* cos φ = √(1 − s²) with s = λuω/g (eq. 2), so no arcsin is taken;
* cos ψ and sin ψ are evaluated in float32 on ψ wrapped to [−π, π) (absolute error ~1e-7, i.e.
  micrometres of position over a run), and the arc-step chord uses sinc(x) ≈ 1 − x²/6 (the
  neglected x⁴/120 term is < 1e-11 for the yaw steps of a motorcycle);
* the signed distance to the survey is evaluated in float32 on positions relative to the survey
  origin (resolution ~1e-5 m).

The scores equal :func:`pipeline.core.metrics.xte_scores` on the full path to a few parts in 1e6.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.navigate import Pose2D
from pipeline.frames import G

TWO_PI = 2.0 * np.pi
INV_TWO_PI = 1.0 / TWO_PI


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
    block_elements: int = 1 << 15,
    lambda_block: int = 8,
) -> dict[str, NDArray]:
    """Scores of the Basic Algorithm for each λ in ``lambdas`` (the keys of ``xte_scores``).

    ``max_roll`` None raises like :func:`pipeline.core.roll.roll_pendulum` when λuω/g reaches 1;
    otherwise sin φ is clipped at ±sin(max_roll).
    """
    from pipeline.core.geometry import _direction_sign
    from pipeline.core.roll import RollDomainError

    t_ns = np.asarray(t_ns, dtype=np.int64)
    u = np.asarray(u, dtype=np.float64)
    w = np.asarray(omega, dtype=np.float64)
    lambdas = np.asarray(lambdas, dtype=np.float64)
    n, k_all = t_ns.size, lambdas.size
    sign = -1.0 if _direction_sign(direction) > 0 else 1.0  # XTE = sign × signed distance
    hw = survey.half_width_m
    cos2_min = np.cos(max_roll) ** 2 if max_roll is not None else 0.0
    c = u * w / G  # eq. 2 without λ
    c2 = c * c
    dt = np.diff(t_ns) * 1e-9
    half_dt = 0.5 * dt
    step = 0.5 * (u[1:] + u[:-1]) * dt  # distance per step
    # Survey frame constants for the closed-form signed distance.
    f32 = np.float32
    ch, sh = f32(np.cos(survey.heading)), f32(np.sin(survey.heading))
    ha, hb, rc = f32(0.5 * survey.length_m), f32(0.5 * survey.width_m), f32(survey.corner_radius_m)
    ea, eb = ha - rc, hb - rc
    t_s = (t_ns - t_ns[0]) * 1e-9
    m = max(16, block_elements // lambda_block)

    out = {
        key: np.empty(k_all)
        for key in (
            "xte_rms_m",
            "xte_p95_m",
            "xte_max_m",
            "on_road_fraction",
            "time_to_leave_road_s",
            "distance_to_leave_road_m",
        )
    }
    out["on_road_first_lap"] = np.zeros(k_all, bool)
    k95 = int(np.ceil(0.95 * n)) - 1
    for b0 in range(0, k_all, lambda_block):
        lam = lambdas[b0 : b0 + lambda_block, None]
        lam2 = lam * lam
        k = lam.shape[0]
        absx = np.empty((k, n), np.float32)
        psi_c = np.full((k, 1), pose0.psi)
        x_c = np.full((k, 1), pose0.x)
        y_c = np.full((k, 1), pose0.y)
        psidot_prev = None
        sumsq = np.zeros(k)
        for a in range(0, n, m):
            b = min(n, a + m)
            cos2 = 1.0 - lam2 * c2[a:b]  # cos²φ from eq. 2: 1 − (λuω/g)²
            if max_roll is None:
                bad = np.argwhere(cos2 <= 0.0)
                if bad.size:
                    i, j = bad[0]
                    raise RollDomainError(
                        f"λuω/g = {lam[i, 0] * c[a + j]:.3f} at sample {a + j}: |λuω/g| must stay below 1 for eq. 2"
                    )
            else:
                np.maximum(cos2, cos2_min, out=cos2)
            psidot = w[a:b] / np.sqrt(cos2)  # eq. 3
            # Steps ending in this chunk: from sample a−1 (carried) or a, to each sample.
            if psidot_prev is None:
                pd = psidot
                d_step, hdt, lo = step[a : b - 1], half_dt[a : b - 1], 1
            else:
                pd = np.concatenate([psidot_prev, psidot], axis=1)
                d_step, hdt, lo = step[a - 1 : b - 1], half_dt[a - 1 : b - 1], 0
            dpsi = (pd[:, 1:] + pd[:, :-1]) * hdt
            psi_end = np.cumsum(dpsi, axis=1)
            psi_end += psi_c
            psi_mid = psi_end - 0.5 * dpsi
            # Wrap to [−π, π) by subtracting whole turns (cheaper than a float modulo), then float32.
            psi_mid -= TWO_PI * np.rint(psi_mid * INV_TWO_PI)
            ang = psi_mid.astype(np.float32)
            chord = d_step - d_step * (dpsi * dpsi) * (1.0 / 24.0)  # d·sinc(Δψ/2) to second order
            x = np.cumsum(chord * np.cos(ang), axis=1)
            x += x_c
            y = np.cumsum(chord * np.sin(ang), axis=1)
            y += y_c
            if lo:  # the first sample of the run is the initial pose itself
                x = np.concatenate([x_c, x], axis=1)
                y = np.concatenate([y_c, y], axis=1)
            psi_c = psi_end[:, -1:]
            x_c, y_c = x[:, -1:], y[:, -1:]
            psidot_prev = psidot[:, -1:]
            # Closed-form signed distance to the centreline (RoundedRectangle.signed_distance), in
            # float32: positions relative to the block are hundreds of metres, resolved to ~10 µm.
            dx = (x - survey.origin_x).astype(np.float32)
            dy = (y - survey.origin_y).astype(np.float32)
            qa = np.abs(dx * ch + dy * sh - ha) - ea
            qb = np.abs(dy * ch - dx * sh - hb) - eb
            pa, pb = np.maximum(qa, 0.0), np.maximum(qb, 0.0)
            sd = np.sqrt(pa * pa + pb * pb)
            sd += np.minimum(np.maximum(qa, qb), 0.0)
            sd -= rc
            sumsq += np.einsum("ij,ij->i", sd, sd, dtype=np.float64)
            absx[:, a:b] = np.abs(sd)
        off = absx > hw
        left = off.any(axis=1)
        first = np.argmax(off, axis=1)
        sl = slice(b0, b0 + k)
        out["xte_rms_m"][sl] = np.sqrt(sumsq / n)
        out["xte_p95_m"][sl] = np.partition(absx, k95, axis=1)[:, k95]
        out["xte_max_m"][sl] = absx.max(axis=1)
        out["on_road_fraction"][sl] = 1.0 - off.mean(axis=1)
        out["time_to_leave_road_s"][sl] = np.where(left, t_s[first], np.nan)
        out["distance_to_leave_road_m"][sl] = np.where(left, dist[first], np.nan)
        if lap_index is not None:
            out["on_road_first_lap"][sl] = ~off[:, : lap_index + 1].any(axis=1)
    del sign  # the statistics use |XTE|; the sign convention matters only for signed outputs
    return out
