"""λ sweeps of the Basic Algorithm: every λ of a grid in one vectorised pass, scoring included.

The sweep works on (λ block × time chunk) tiles small enough to stay in cache, carrying the yaw
and position integrals from one chunk to the next, and accumulates the scores as it goes. It
evaluates exactly the equations of :func:`pipeline.core.navigate.navigate_basic` (eqs. 1–3 and
the arc-step position integral) with two shortcuts that change nothing at the metre level:

* cos φ = √(1 − s²) with s = λuω/g (eq. 2), so no arcsin is taken;
* positions are integrated in the survey's own frame, cos ψ and sin ψ evaluated in float32 on a
  heading carried within ±π from chunk to chunk (absolute error ~1e-6, i.e. micrometres of
  position over a run), and the arc-step chord factor sinc(Δψ/2) is taken as 1 (the neglected
  Δψ²/24 is below 1e-5 for the yaw steps of a motorcycle at 100 Hz);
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
    block_elements: int = 1 << 16,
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
    _direction_sign(direction)  # validates it; the statistics need only |XTE|, the same either way
    hw = survey.half_width_m
    cos2_min = np.cos(max_roll) ** 2 if max_roll is not None else 0.0
    c = u * w / G  # eq. 2 without λ
    c2 = c * c
    dt = np.diff(t_ns) * 1e-9
    half_dt = 0.5 * dt
    step = 0.5 * (u[1:] + u[:-1]) * dt  # distance per step
    # Survey frame constants for the closed-form signed distance.
    f32 = np.float32
    a0, b0_ = (float(v) for v in survey.to_local(np.array(pose0.x), np.array(pose0.y)))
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
        # Integrate in the survey's own frame (a along its first side, b to its right): the
        # heading relative to that side is ψ − heading, and no per-sample rotation is needed.
        psi_c = np.full((k, 1), pose0.psi - survey.heading)
        a_c = np.full((k, 1), a0)
        b_c = np.full((k, 1), b0_)
        sumsq = np.zeros(k)
        n_off = np.zeros(k, np.int64)
        first = np.full(k, -1, np.int64)
        peak = np.zeros(k, np.float32)
        # Work buffers reused by every tile: allocating fresh arrays per operation costs more
        # than the arithmetic (page faults on every large temporary).
        buf = {name: np.empty((k, m + 1)) for name in ("pd", "dpsi", "psi", "la", "lb", "tmp")}
        buf32 = {
            name: np.empty((k, m + 1), np.float32) for name in ("ang", "trig", "qa", "qb", "sd")
        }
        for a in range(0, n, m):
            b = min(n, a + m)
            lo = max(a - 1, 0)  # steps ending in this chunk start at sample a − 1 (or at 0)
            ns = b - lo - 1  # steps in this chunk
            pd = buf["pd"][:, : b - lo]
            np.multiply(lam2, c2[lo:b], out=pd)
            np.subtract(1.0, pd, out=pd)  # cos²φ from eq. 2: 1 − (λuω/g)²
            if max_roll is None:
                bad = np.argwhere(pd <= 0.0)
                if bad.size:
                    i, j = bad[0]
                    raise RollDomainError(
                        f"λuω/g = {lam[i, 0] * c[lo + j]:.3f} at sample {lo + j}: |λuω/g| must stay below 1 for eq. 2"
                    )
            else:
                np.maximum(pd, cos2_min, out=pd)
            np.sqrt(pd, out=pd)
            np.divide(w[lo:b], pd, out=pd)  # ψ̇ = ω / cos φ, eq. 3
            dpsi = buf["dpsi"][:, :ns]
            np.add(pd[:, 1:], pd[:, :-1], out=dpsi)
            np.multiply(dpsi, half_dt[lo : b - 1], out=dpsi)
            psi = buf["psi"][:, :ns]
            np.cumsum(dpsi, axis=1, out=psi)
            np.add(psi, psi_c, out=psi)
            last = psi[:, -1:].copy()
            # Mid-step heading. The carried heading is kept within ±π, so a chunk's angles stay
            # small enough for float32 (its yaw change is at most tens of radians).
            tmp = buf["tmp"][:, :ns]
            np.multiply(dpsi, -0.5, out=tmp)
            np.add(tmp, psi, out=tmp)
            ang = buf32["ang"][:, :ns]
            ang[...] = tmp
            trig = buf32["trig"][:, :ns]
            d_step = step[lo : b - 1]
            off0 = 1 if a == 0 else 0  # the first sample of the run is the initial pose itself
            for name, fn, carry in (("la", np.cos, a_c), ("lb", np.sin, b_c)):
                out_arr = buf[name][:, : ns + off0]
                fn(ang, out=trig)
                tmp[...] = trig
                np.multiply(tmp, d_step, out=tmp)
                np.cumsum(tmp, axis=1, out=out_arr[:, off0:])
                np.add(out_arr[:, off0:], carry, out=out_arr[:, off0:])
                if off0:
                    out_arr[:, :1] = carry
            la, lb = buf["la"][:, : ns + off0], buf["lb"][:, : ns + off0]
            psi_c = last - TWO_PI * np.rint(last * INV_TWO_PI)
            a_c, b_c = la[:, -1:].copy(), lb[:, -1:].copy()
            # Closed-form signed distance to the centreline (RoundedRectangle.signed_distance), in
            # float32: positions relative to the block are hundreds of metres, resolved to ~10 µm.
            L = ns + off0
            qa, qb, sd = buf32["qa"][:, :L], buf32["qb"][:, :L], buf32["sd"][:, :L]
            qa[...] = la
            np.subtract(qa, ha, out=qa)
            np.abs(qa, out=qa)
            np.subtract(qa, ea, out=qa)
            qb[...] = lb
            np.subtract(qb, hb, out=qb)
            np.abs(qb, out=qb)
            np.subtract(qb, eb, out=qb)
            pa = np.maximum(qa, 0.0, out=buf32["trig"][:, :L])
            np.multiply(pa, pa, out=pa)
            np.maximum(qb, 0.0, out=sd)
            np.multiply(sd, sd, out=sd)
            np.add(sd, pa, out=sd)
            np.sqrt(sd, out=sd)
            np.maximum(qa, qb, out=qa)
            np.minimum(qa, 0.0, out=qa)
            np.add(sd, qa, out=sd)
            np.subtract(sd, rc, out=sd)
            sumsq += np.einsum("ij,ij->i", sd, sd, dtype=np.float64)
            ab = np.abs(sd, out=absx[:, a:b])
            # Road-edge statistics while the tile is in cache: count, first exit, maximum.
            off = ab > hw
            n_off += off.sum(axis=1)
            hit = off.any(axis=1) & (first < 0)
            first[hit] = a + np.argmax(off[hit], axis=1)
            np.maximum(peak, ab.max(axis=1), out=peak)
        left = first >= 0
        fi = np.maximum(first, 0)
        sl = slice(b0, b0 + k)
        out["xte_rms_m"][sl] = np.sqrt(sumsq / n)
        out["xte_p95_m"][sl] = np.partition(absx, k95, axis=1)[:, k95]
        out["xte_max_m"][sl] = peak
        out["on_road_fraction"][sl] = 1.0 - n_off / n
        out["time_to_leave_road_s"][sl] = np.where(left, t_s[fi], np.nan)
        out["distance_to_leave_road_m"][sl] = np.where(left, dist[fi], np.nan)
        if lap_index is not None:
            out["on_road_first_lap"][sl] = ~left | (first > lap_index)
    return out
