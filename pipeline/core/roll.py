"""Roll models φ(u, ω): roll from forward speed and the frame-fixed yaw gyro.

The point-mass pendulum of eq. 2 / C.3, the inverted slab C.8, Avery's minor-radius model C.10,
the arctan form E.18 and a toroidal-tyre model without λ, all with the signature
``model(u, omega, *params, g=, max_roll=) -> (φ, n_clipped)``; plus roll integrated from the
roll-rate gyro (Simplified Algorithm) and the registry :data:`ROLL_MODELS`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from pipeline.errors import ModelError
from pipeline.frames import G


class RollDomainError(ModelError):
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


# ---------------------------------------------------------------------------------------------
# The other roll models of Appendix C (and E.18, and the tyre-geometry model of the simulator).
#
# Every model is an implicit equation in φ. Each is odd in (φ, ω) (u ≥ 0), so it is solved for
# |uω/g| on φ ∈ [0, π/2) and the sign of ω is restored: φ(−ω) = −φ(ω) holds exactly. On
# [0, π/2) each equation can be written P(φ) = |uω/g| with P(0) = 0 and P increasing up to a
# branch peak φ_peak (π/2 for the pendulum): the physical root is the one on that increasing
# branch (it is the branch continuous with φ = 0 at ω = 0), found by vectorised bisection, which
# converges to adjacent floating-point numbers in 64 halvings. |uω/g| ≥ P(φ_peak) means the model
# has no real roll there.
#
# Domain / clip policy (that of roll_pendulum): with ``max_roll`` None a sample without a solution
# raises RollDomainError naming the first such sample; otherwise such samples get
# ±min(max_roll, φ_peak), roots beyond ±max_roll are clipped to ±max_roll, and the number of
# samples so treated is returned. NaN inputs give NaN roll and are neither errors nor clipped.
# ---------------------------------------------------------------------------------------------

_N_BISECT = 64


def _bisect_increasing(fun, target: NDArray, lo: NDArray, hi: NDArray) -> NDArray:
    """φ in [lo, hi] with fun(φ) = target, fun increasing there (vectorised bisection)."""
    lo = np.array(lo, dtype=np.float64, copy=True)
    hi = np.array(hi, dtype=np.float64, copy=True)
    for _ in range(_N_BISECT):
        mid = 0.5 * (lo + hi)
        below = fun(mid) < target
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    return 0.5 * (lo + hi)


def _bisect_sign_change(fun, lo: NDArray, hi: NDArray) -> NDArray:
    """The point in [lo, hi] where fun changes from positive to non-positive (fun(lo) > 0)."""
    lo = np.array(lo, dtype=np.float64, copy=True)
    hi = np.array(hi, dtype=np.float64, copy=True)
    for _ in range(_N_BISECT):
        mid = 0.5 * (lo + hi)
        pos = fun(mid) > 0
        lo = np.where(pos, mid, lo)
        hi = np.where(pos, hi, mid)
    return lo  # the side where fun > 0: never the excluded end point π/2


def _finish(
    model: str,
    phi_abs: NDArray,
    ok: NDArray,
    phi_peak: NDArray,
    sign: NDArray,
    c: NDArray,
    max_roll: float | None,
) -> tuple[NDArray, int]:
    """Apply the domain/clip policy shared with :func:`roll_pendulum` and restore the sign."""
    if max_roll is None:
        bad = np.flatnonzero(~ok)
        if bad.size:
            i = int(bad[0])
            raise RollDomainError(
                f"{model} roll model: uω/g = {c.flat[i]:.4f} at sample {i} has no real roll angle "
                f"in (−π/2, π/2) (the model's largest attainable |uω/g| there is exceeded)"
            )
        return sign * phi_abs, 0
    phi_abs = np.where(ok, phi_abs, np.minimum(max_roll, phi_peak))
    over = ok & (phi_abs > max_roll)
    n_clipped = int(np.count_nonzero(~ok | over))
    return sign * np.minimum(phi_abs, max_roll), n_clipped


def _prepare(u: NDArray, omega: NDArray, g: float, *params: NDArray):
    """Broadcast inputs; return c = uω/g, |c|, sign(ω·u) (+1 at 0), a NaN mask and the params."""
    arrays = np.broadcast_arrays(
        np.asarray(u, dtype=np.float64),
        np.asarray(omega, dtype=np.float64),
        *map(np.asarray, params),
    )
    u_b, w_b = arrays[0], arrays[1]
    c = u_b * w_b / g
    sign = np.where(c < 0, -1.0, 1.0)
    nan = np.isnan(c)
    return (
        c,
        np.where(nan, 0.0, np.abs(c)),
        sign,
        nan,
        w_b,
        [a.astype(np.float64) for a in arrays[2:]],
    )


def roll_slab(
    u: NDArray,
    omega: NDArray,
    k: float | NDArray,
    *,
    g: float = G,
    max_roll: float | None = None,
) -> tuple[NDArray, int]:
    """Roll of the inverted rectangular slab, sin φ = uω/g + ω² k tan φ (eq. C.8).

    ``k = (λ₁ − λ₃)/(m g l)`` [s²] (principal inertias of the plate about its centre of mass, λ₁
    about the plate's long in-plane axis, eqs. C.5–C.8). With a = ω²k the equation is
    P(φ) = sin φ − a tan φ = uω/g:

    * a ≤ 0 (λ₁ ≤ λ₃): P increases monotonically on [0, π/2) (to +∞ if a < 0, to 1 if a = 0);
    * 0 < a < 1: P increases up to φ_peak = arccos(a^{1/3}) (P′ = cos φ − a sec²φ = 0), after which
      a second, unphysical root lies on the falling branch; only the rising branch is used;
    * a ≥ 1: P ≤ 0 on [0, π/2): only uω = 0 (φ = 0) has a solution.

    k → 0 recovers the pendulum sin φ = uω/g (eq. C.3). Returns (φ, n_clipped).
    """
    c, ca, sign, nan, w, (kk,) = _prepare(u, omega, g, k)
    a = w**2 * kk
    a_pos = np.clip(a, 0.0, 1.0)
    phi_peak = np.where(a > 0, np.arccos(np.cbrt(a_pos)), np.pi / 2)
    p_peak = np.where(a > 0, np.sin(phi_peak) - a * np.tan(phi_peak), np.where(a < 0, np.inf, 1.0))
    ok = (ca < p_peak) | (ca == 0) | nan
    hi = np.where(ok, phi_peak, 0.0)
    phi_abs = _bisect_increasing(lambda p: np.sin(p) - a * np.tan(p), ca, np.zeros_like(ca), hi)
    phi_abs = np.where(ca == 0, 0.0, phi_abs)
    phi, n = _finish("slab (C.8)", phi_abs, ok, phi_peak, sign, c, max_roll)
    return np.where(nan, np.nan, phi), n


def roll_avery(
    u: NDArray,
    omega: NDArray,
    r: float | NDArray,
    l: float | NDArray,  # noqa: E741  (the thesis's symbol)
    *,
    g: float = G,
    max_roll: float | None = None,
) -> tuple[NDArray, int]:
    """Roll of Avery's minor-radius model, sin φ = (uω/g)(1 + r/(l cos φ)) (eq. C.10).

    ``r`` is the radius of the rolling disk (the tyre's minor radius) and ``l`` the pendulum length
    [m], r ≥ 0, l > 0. Dividing by 1 + ρ sec φ (ρ = r/l) gives
    P(φ) = sin φ cos φ / (cos φ + ρ) = uω/g, with P(0) = 0 = P(π/2) for ρ > 0 and a single peak
    where P′ ∝ cos 2φ (cos φ + ρ) + sin²φ cos φ = 0. r → 0 recovers eq. C.3. Returns (φ, n_clipped).
    """
    c, ca, sign, nan, _, (rr, ll) = _prepare(u, omega, g, r, l)
    if np.any(rr < 0) or np.any(ll <= 0):
        raise ValueError("roll_avery needs r >= 0 and l > 0")
    rho = rr / ll

    def p_fun(p: NDArray) -> NDArray:
        return np.sin(p) * np.cos(p) / (np.cos(p) + rho)

    def dp_num(p: NDArray) -> NDArray:  # numerator of P′(φ)
        return np.cos(2 * p) * (np.cos(p) + rho) + np.sin(p) ** 2 * np.cos(p)

    zero = np.zeros_like(ca)
    phi_peak = _bisect_sign_change(dp_num, zero, np.full_like(ca, np.pi / 2))
    p_peak = p_fun(phi_peak)
    ok = (ca < p_peak) | (ca == 0) | nan
    phi_abs = _bisect_increasing(p_fun, ca, zero, np.where(ok, phi_peak, 0.0))
    phi_abs = np.where(ca == 0, 0.0, phi_abs)
    phi, n = _finish("avery (C.10)", phi_abs, ok, phi_peak, sign, c, max_roll)
    return np.where(nan, np.nan, phi), n


def roll_arctan(
    u: NDArray,
    omega: NDArray,
    *,
    g: float = G,
    max_roll: float | None = None,
) -> tuple[NDArray, int]:
    """Roll of eq. E.18, φ = arctan(vψ̇/g), written with the signals actually measured.

    Derivation. E.18 needs the yaw rate ψ̇, but the frame-fixed gyro measures ω = ω₃ = ψ̇ cos φ
    (eq. 1; D.6 with θ = 0), so ψ̇ = ω sec φ (E.5) and E.18 becomes the implicit equation

        tan φ = u ω sec φ / g.

    Multiplying by cos φ (> 0 on (−π/2, π/2), so no root is gained or lost) gives
    sin φ = uω/g: E.18 with the measured ω is *exactly* the point-mass pendulum C.3 / eq. 2 with
    λ = 1 (the arctan form is the thin-tyre steady-turn balance in ψ̇, the pendulum form the same
    balance in ω). The unique root in (−π/2, π/2) is φ = arcsin(uω/g) for |uω/g| < 1 and there is
    none otherwise, so this solves the implicit equation in closed form with the pendulum's
    domain/clip policy. Returns (φ, n_clipped).
    """
    return roll_pendulum(u, omega, 1.0, g=g, max_roll=max_roll)


def roll_toroidal(
    u: NDArray,
    omega: NDArray,
    h: float | NDArray,
    t: float | NDArray,
    *,
    g: float = G,
    max_roll: float | None = None,
) -> tuple[NDArray, int]:
    """Roll of a machine with toroidal tyres, no λ: the inverse of ``roll_steady_toroidal``.

    The machine leans φ = φ₀ + asin(k sin φ₀), k = t/(h − t), tan φ₀ = uψ̇/g (Cossalter, Motorcycle Dynamics, steady turning with toroidal tyres:
    centre-of-mass height h, crown radius t; :func:`pipeline.sim.vehicle.roll_steady_toroidal`),
    and the gyro reads ω = ψ̇ cos φ. Eliminating ψ̇: tan φ₀ = uω/(g cos φ), so with
    φ(φ₀) = φ₀ + asin(k sin φ₀) the unknown φ₀ solves

        H(φ₀) = tan φ₀ · cos(φ₀ + asin(k sin φ₀)) = uω/g.

    H(0) = 0, H rises to a peak and falls back to 0 where φ(φ₀) = π/2 (for k > 0), so the physical
    root lies on the rising branch (bisection on H′ for the peak, then on H). φ is then
    φ₀ + asin(k sin φ₀). t → 0 gives H = sin φ₀ = sin φ: the pendulum C.3. Needs 0 ≤ t < h/2 (so
    k < 1). Returns (φ, n_clipped).
    """
    c, ca, sign, nan, _, (hh, tt) = _prepare(u, omega, g, h, t)
    if np.any(tt < 0) or np.any(2 * tt >= hh):
        raise ValueError(
            "roll_toroidal needs 0 <= t < h/2 (crown radius below half the CoM height)"
        )
    k = tt / (hh - tt)

    def lean(p0: NDArray) -> NDArray:
        return p0 + np.arcsin(k * np.sin(p0))

    def h_fun(p0: NDArray) -> NDArray:
        return np.tan(p0) * np.cos(lean(p0))

    def dh(p0: NDArray) -> NDArray:
        beta = np.arcsin(k * np.sin(p0))
        dbeta = k * np.cos(p0) / np.cos(beta)
        return np.cos(p0 + beta) / np.cos(p0) ** 2 - np.tan(p0) * np.sin(p0 + beta) * (1 + dbeta)

    zero = np.zeros_like(ca)
    # φ₀ where the lean reaches π/2 (lean is increasing in φ₀ for k < 1).
    p0_lim = _bisect_sign_change(lambda p0: np.pi / 2 - lean(p0), zero, np.full_like(ca, np.pi / 2))
    p0_peak = _bisect_sign_change(dh, zero, p0_lim)
    h_peak = h_fun(p0_peak)
    ok = (ca < h_peak) | (ca == 0) | nan
    p0 = _bisect_increasing(h_fun, ca, zero, np.where(ok, p0_peak, 0.0))
    phi_abs = np.where(ca == 0, 0.0, lean(p0))
    phi, n = _finish("toroidal", phi_abs, ok, lean(p0_peak), sign, c, max_roll)
    return np.where(nan, np.nan, phi), n


def roll_integrated(
    t_ns: NDArray[np.int64], roll_rate: NDArray, phi0: float = 0.0
) -> tuple[NDArray, int]:
    """Roll from integrating the roll-rate gyro (the Simplified Algorithm, Flowchart 3).

    D.7, second row: φ̇ = ω₁ cos θ + ω₃ sin θ; with θ = 0 (a motorcycle pitches very little) this
    is φ̇ = ω₁, integrated by the trapezoidal rule from φ(t₀) = ``phi0``. There is no domain to
    leave, so n_clipped is always 0 (kept for the (φ, n_clipped) convention). Errors in ω₁ grow
    as O(t) in φ (D.27: δφ̇ = δω₁), the wander of Fig. 13.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    w1 = np.asarray(roll_rate, dtype=np.float64)
    if w1.shape[-1] != t_ns.shape[0]:
        raise ValueError(f"roll_rate has {w1.shape[-1]} samples, t_ns {t_ns.shape[0]}")
    dt = np.diff(t_ns) * 1e-9
    phi = np.empty_like(w1)
    phi[..., 0] = 0.0
    np.cumsum(0.5 * (w1[..., 1:] + w1[..., :-1]) * dt, axis=-1, out=phi[..., 1:])
    return phi + phi0, 0


def _zero_phase_lowpass(x: NDArray, fs_hz: float, cutoff_hz: float) -> NDArray:
    """A 2nd-order Butterworth run forward and backward (zero phase, gain 1 at DC)."""
    from pipeline.core.iir import butter_lowpass_sos, sosfiltfilt

    if not 0 < cutoff_hz < 0.5 * fs_hz:
        raise ValueError(f"crossover_hz={cutoff_hz} must lie in (0, fs/2 = {0.5 * fs_hz})")
    sos = butter_lowpass_sos(2, cutoff_hz, fs_hz)
    n = np.asarray(x).shape[-1]
    return sosfiltfilt(sos, x, axis=-1, padlen=min(3 * 5, n - 1))


def roll_fused_complementary(
    t_ns: NDArray[np.int64],
    roll_low: NDArray,
    roll_rate: NDArray,
    crossover_hz: float = 0.1,
) -> NDArray:
    """Pendulum roll at low frequency, the integrated roll-rate gyro at high frequency.

    φ = L(φ_p) + (φ_i − L(φ_i)), with φ_p the steady-turn roll (eq. 2 or another (u, ω) model),
    φ_i = ∫ω₁ dt (D.7 with θ = 0, the Simplified Algorithm's roll) and L a zero-phase low-pass
    at ``crossover_hz``. L + (1 − L) = 1, so a roll that both agree on passes unchanged. Where
    the gyro is exact, φ − φ_true = L(φ_p − φ_true): the pendulum's transient error (the lean
    leading the turn) is low-passed away. Where the pendulum is exact, φ − φ_true = (1 − L)(φ_i −
    φ_true): a roll-rate bias b makes φ_i drift as b·t, a ramp that the zero-phase L passes
    whole, so 1 − L removes it (away from the ends of the record). Batch and zero-phase: the
    fused roll neither lags nor leads. ``roll_low`` may have a leading λ axis (k, n).
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    fs = 1e9 / float(np.median(np.diff(t_ns)))
    phi_i, _ = roll_integrated(t_ns, np.asarray(roll_rate, dtype=np.float64))
    hp = phi_i - _zero_phase_lowpass(phi_i, fs, crossover_hz)
    return _zero_phase_lowpass(np.asarray(roll_low, dtype=np.float64), fs, crossover_hz) + hp


def roll_fused_kalman(
    t_ns: NDArray[np.int64],
    roll_low: NDArray,
    roll_rate: NDArray,
    crossover_hz: float = 0.1,
    bias_time_constant_s: float = 100.0,
) -> tuple[NDArray, NDArray]:
    """Roll and roll-rate bias from a two-state Kalman filter and RTS smoother (zero phase).

    State x = (φ, b): φ_{k+1} = φ_k + (ω₁ − b)Δt + w_φ, b_{k+1} = b_k + w_b; measurement
    φ_p = φ + v (the steady-turn roll, whose transient error is the "noise"). With a measurement
    noise density of 1 and q_φ = (2π f_c)² per second the filter's bandwidth is about f_c, as the
    complementary filter's;
    q_b = (2π f_c)²/τ_b² lets the bias wander on the scale τ_b. The Rauch-Tung-Striebel pass
    makes the estimate zero-phase for batch use. Returns (φ, b).
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    z = np.asarray(roll_low, dtype=np.float64)
    w1 = np.asarray(roll_rate, dtype=np.float64)
    n = t_ns.size
    dt = np.diff(t_ns) * 1e-9
    q_phi = (2 * np.pi * crossover_hz) ** 2
    q_b = q_phi / bias_time_constant_s**2
    # A sampled measurement of variance r is a continuous one of density r·Δt: r = 1/Δt gives
    # density 1, and the bandwidth √(q_φ / 1) = 2π f_c whatever the sample rate.
    r = 1.0 / float(np.median(dt)) if n > 1 else 1.0
    if n < 2:
        return z.copy(), np.zeros(n)
    return _kalman_rts()(dt, z, w1, q_phi, q_b, r, (2 * np.pi * crossover_hz) ** 2)


def _kalman_rts_py(dt, z, w1, q_phi, q_b, r, p_b0):  # pragma: no cover - compiled below
    """Forward Kalman filter and RTS smoother of :func:`roll_fused_kalman`, in scalars.

    F = [[1, −Δt], [0, 1]], B u = (ω̄₁Δt, 0), Q = diag(q_φΔt, q_bΔt), H = (1, 0): written out
    element by element so the compiled loop allocates nothing per sample.

    Only the filtered states and covariances are stored (40 B per sample): the smoother
    recomputes each prediction from them with the forward pass's own arithmetic, so it sees
    the very values the forward pass had (storing them too cost another 40 B per sample).
    """
    n = z.size
    xf = np.empty((n, 2))
    pf = np.empty((n, 3))  # p00, p01, p11 (symmetric)
    x0, x1 = z[0], 0.0
    p00, p01, p11 = 1.0, 0.0, p_b0
    for k in range(n):
        if k:
            h = dt[k - 1]
            x0 = x0 - h * x1 + 0.5 * (w1[k] + w1[k - 1]) * h
            a00 = p00 - 2 * h * p01 + h * h * p11 + q_phi * h
            a01 = p01 - h * p11
            p00, p01, p11 = a00, a01, p11 + q_b * h
        s_ = p00 + r
        g0, g1 = p00 / s_, p01 / s_
        innov = z[k] - x0
        x0, x1 = x0 + g0 * innov, x1 + g1 * innov
        p00, p01, p11 = p00 - g0 * p00, p01 - g0 * p01, p11 - g1 * p01
        xf[k, 0], xf[k, 1] = x0, x1
        pf[k, 0], pf[k, 1], pf[k, 2] = p00, p01, p11
    xs = xf  # smoothed in place: step k reads the filtered k and the smoothed k + 1
    for k in range(n - 2, -1, -1):
        h = dt[k]
        f0, f1 = xf[k, 0], xf[k, 1]
        p00, p01, p11 = pf[k, 0], pf[k, 1], pf[k, 2]
        # The prediction to k + 1, as the forward pass computed it.
        xp0 = f0 - h * f1 + 0.5 * (w1[k + 1] + w1[k]) * h
        xp1 = f1
        q00 = p00 - 2 * h * p01 + h * h * p11 + q_phi * h
        q01 = p01 - h * p11
        q11 = p11 + q_b * h
        # C = Pf Fᵀ Pp⁻¹ (2x2)
        f00 = p00 - h * p01
        f01 = p01
        f10 = p01 - h * p11
        f11 = p11
        det = q00 * q11 - q01 * q01
        i00, i01, i11 = q11 / det, -q01 / det, q00 / det
        c00 = f00 * i00 + f01 * i01
        c01 = f00 * i01 + f01 * i11
        c10 = f10 * i00 + f11 * i01
        c11 = f10 * i01 + f11 * i11
        d0 = xs[k + 1, 0] - xp0
        d1 = xs[k + 1, 1] - xp1
        xs[k, 0] = f0 + c00 * d0 + c01 * d1
        xs[k, 1] = f1 + c10 * d0 + c11 * d1
    return xs[:, 0], xs[:, 1]


@functools.cache
def _kalman_rts():
    """The compiled filter-smoother, built on first use: importing numba is about 0.2 s of a
    job's start-up, paid by stages that import this module but never fuse (the exports)."""
    try:
        from pipeline.jit import numba

        return numba.njit(cache=True)(_kalman_rts_py)
    except ImportError:  # pragma: no cover - numba is a dependency
        return _kalman_rts_py


#: Roll estimates that fuse a (u, ω) model with the roll-rate gyro (they need t and ω₁ too).
FUSED_ROLL_MODELS = ("fused", "fused_kf")


def roll_fused(
    name: str,
    t_ns: NDArray[np.int64],
    u: NDArray,
    omega: NDArray,
    roll_rate: NDArray,
    params: dict | None = None,
    *,
    max_roll: float | None,
) -> tuple[NDArray, int]:
    """``fused`` (complementary) or ``fused_kf`` (Kalman): the low-frequency roll from
    ``params["base"]`` (a :data:`ROLL_MODELS` name, default the pendulum with ``lam``) and the
    roll-rate gyro above ``params["crossover_hz"]``. Returns (φ, n_clipped of the base model)."""
    prm = dict(params or {})
    base = prm.pop("base", "pendulum")
    fc = float(prm.pop("crossover_hz", 0.1))
    tau = float(prm.pop("bias_time_constant_s", 100.0))
    phi_low, n_clipped = roll_model(base, u, omega, prm, max_roll=max_roll)
    if name == "fused":
        phi = roll_fused_complementary(t_ns, phi_low, roll_rate, fc)
    elif name == "fused_kf":
        phi, _ = roll_fused_kalman(t_ns, phi_low, roll_rate, fc, tau)
    else:
        raise ValueError(f"unknown fused roll model {name!r}; known: {FUSED_ROLL_MODELS}")
    if max_roll is not None:
        phi = np.clip(phi, -max_roll, max_roll)
    return phi, n_clipped


#: The (u, ω) roll models, by name. Each takes (u, omega, *params, g=, max_roll=) and returns
#: (φ, n_clipped). ``roll_integrated`` is not a (u, ω) model and is not listed.
ROLL_MODELS: dict[str, Callable[..., tuple[NDArray, int]]] = {
    "pendulum": roll_pendulum,  # params: lam
    "slab": roll_slab,  # params: k
    "avery": roll_avery,  # params: r, l
    "arctan": roll_arctan,  # params: none
    "toroidal": roll_toroidal,  # params: h, t
}


def roll_model(
    name: str,
    u: NDArray,
    omega: NDArray,
    params: dict | None = None,
    *,
    max_roll: float | None,
) -> tuple[NDArray, int]:
    """Uniform entry: ``ROLL_MODELS[name](u, omega, **params, max_roll=max_roll)``.

    ``params`` holds the model's keyword parameters (``{"lam": 1.1}``, ``{"k": …}``,
    ``{"r": …, "l": …}``, ``{}``, ``{"h": …, "t": …}``; ``g`` may be given too).
    Returns (φ, n_clipped).
    """
    try:
        fun = ROLL_MODELS[name]
    except KeyError:
        raise ValueError(f"unknown roll model {name!r}; known: {sorted(ROLL_MODELS)}") from None
    params = params or {}
    if _blockwise(u, omega, params, max_roll):
        return _roll_blockwise(name, fun, u, omega, params, max_roll)
    return _call_model(name, fun, u, omega, params, max_roll)


#: Samples per block when a long record's roll is solved a block at a time.
_ROLL_BLOCK = 65_536


def _blockwise(u: NDArray, omega: NDArray, params: dict, max_roll: float | None) -> bool:
    """Whether a roll is solved a block at a time: long 1-D records with scalar parameters.

    The models are elementwise, but their bisections hold a dozen temporaries of the input's
    size (~100 B per sample); blocks bound them. With ``max_roll`` None a domain error names
    its sample, so such calls are left whole.
    """
    return (
        max_roll is not None
        and isinstance(u, np.ndarray)
        and isinstance(omega, np.ndarray)
        and u.ndim == 1
        and u.shape == omega.shape
        and u.size > _ROLL_BLOCK
        and all(np.ndim(v) == 0 for v in params.values())
    )


def _roll_blockwise(
    name: str, fun: Callable, u: NDArray, omega: NDArray, params: dict, max_roll: float
) -> tuple[NDArray, int]:
    """:func:`roll_model` a block of samples at a time; every sample gets the value the whole
    record would give it (the math is elementwise), the clipped counts add up."""
    phi = np.empty(u.shape)
    n_clipped = 0
    for a in range(0, u.size, _ROLL_BLOCK):
        b = a + _ROLL_BLOCK
        phi[a:b], n = _call_model(name, fun, u[a:b], omega[a:b], params, max_roll)
        n_clipped += n
    return phi, n_clipped


def _call_model(
    name: str, fun: Callable, u: NDArray, omega: NDArray, params: dict, max_roll: float | None
) -> tuple[NDArray, int]:
    try:
        return fun(u, omega, **params, max_roll=max_roll)
    except TypeError as exc:
        raise ValueError(f"roll model {name!r}: bad parameters {params!r} ({exc})") from exc
