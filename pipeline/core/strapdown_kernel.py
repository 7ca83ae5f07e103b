"""The Complete Algorithm's RK4 loop (:func:`pipeline.core.strapdown.strapdown_complete`), compiled.

The loop was Python floats and lists, 30 µs a step: 0.5 s of every navigate and sweep job of
the default campaign, and about two minutes for an hour at 1 kHz. This is the same arithmetic
in the same order (numba without fastmath keeps IEEE semantics: no FMA contraction, no
reassociation; ``math.sin``/``math.cos`` are the C library's, as CPython's are), so the states
are the same doubles; ``tests/test_strapdown.py`` compares it with its own source run by
CPython (``py_func``).

Imported by :func:`pipeline.core.strapdown._integrate_complete` only, so a job that never
integrates the Complete Algorithm does not load numba for it.
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.jit import numba


@numba.njit(inline="always")
def _complete_rhs(psi, phi, theta, v1, v2, v3, w1, w2, w3, s1, s2, s3, g):
    """Time derivative of (ψ, φ, θ, v₁, v₂, v₃, x, y, z) for body rates w and signal s = −f."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    tf = sf / cf
    # Euler angle rates, eq. D.7.
    psi_d = (-st * w1 + ct * w3) / cf
    phi_d = ct * w1 + st * w3
    theta_d = tf * st * w1 + w2 - tf * ct * w3
    # Accelerometer signal resolved on {a_i}, eq. D.11 (q_i = F_ij s_j).
    q1 = ct * s1 + st * s3
    q2 = sf * st * s1 + cf * s2 - sf * ct * s3
    q3 = -cf * st * s1 + sf * s2 + cf * ct * s3
    # Velocity along the yawing basis, eq. D.12 (ȧ₁ = ψ̇a₂, ȧ₂ = −ψ̇a₁, ȧ₃ = 0).
    v1_d = -q1 + psi_d * v2
    v2_d = -q2 - psi_d * v1
    v3_d = -q3 + g
    # Position: ẋ = v₁a₁ + v₂a₂ + v₃a₃ with a₁ = (cos ψ, sin ψ, 0), a₂ = (−sin ψ, cos ψ, 0) (D.1).
    cp, sp = math.cos(psi), math.sin(psi)
    return (psi_d, phi_d, theta_d, v1_d, v2_d, v3_d, v1 * cp - v2 * sp, v1 * sp + v2 * cp, v3)


@numba.njit(cache=True, nogil=True)
def rk4_complete(t_ns, w1, w2, w3, f1, f2, f3, y0, g, keep, out):  # pragma: no cover - compiled
    """Classical RK4 of the Complete Algorithm from state ``y0`` (9,) over the samples
    ``t_ns`` (n,), body rates ``w1..w3`` and specific force ``f1..f3`` (n,) each (the thesis's
    s = −f; inputs linear between samples: the mid-step value is the mean of the two samples).
    ``out[i]`` (n,) receives the history of state ``keep[i]``; returns the final state (9,).
    """
    n = t_ns.shape[0]
    y = y0.copy()
    k1 = np.empty(9)
    k2 = np.empty(9)
    k3 = np.empty(9)
    k4 = np.empty(9)
    tmp = np.empty(9)
    if n == 0:  # no sample to write (numba does not check bounds)
        return y
    for i in range(keep.size):
        out[i, 0] = y[keep[i]]
    for k in range(n - 1):
        h = (t_ns[k + 1] - t_ns[k]) * 1e-9
        wa1, wa2, wa3 = w1[k], w2[k], w3[k]
        wb1, wb2, wb3 = w1[k + 1], w2[k + 1], w3[k + 1]
        sa1, sa2, sa3 = -f1[k], -f2[k], -f3[k]
        sb1, sb2, sb3 = -f1[k + 1], -f2[k + 1], -f3[k + 1]
        wm1, wm2, wm3 = 0.5 * (wa1 + wb1), 0.5 * (wa2 + wb2), 0.5 * (wa3 + wb3)
        sm1, sm2, sm3 = 0.5 * (sa1 + sb1), 0.5 * (sa2 + sb2), 0.5 * (sa3 + sb3)
        r = _complete_rhs(y[0], y[1], y[2], y[3], y[4], y[5], wa1, wa2, wa3, sa1, sa2, sa3, g)
        for j in range(9):
            k1[j] = r[j]
            tmp[j] = y[j] + 0.5 * h * k1[j]
        r = _complete_rhs(
            tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5], wm1, wm2, wm3, sm1, sm2, sm3, g
        )
        for j in range(9):
            k2[j] = r[j]
            tmp[j] = y[j] + 0.5 * h * k2[j]
        r = _complete_rhs(
            tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5], wm1, wm2, wm3, sm1, sm2, sm3, g
        )
        for j in range(9):
            k3[j] = r[j]
            tmp[j] = y[j] + h * k3[j]
        r = _complete_rhs(
            tmp[0], tmp[1], tmp[2], tmp[3], tmp[4], tmp[5], wb1, wb2, wb3, sb1, sb2, sb3, g
        )
        for j in range(9):
            k4[j] = r[j]
            y[j] = y[j] + h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        for i in range(keep.size):
            out[i, k + 1] = y[keep[i]]
    return y
