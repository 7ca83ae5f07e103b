"""The CDLF motorcycle model of the thesis's Appendix A, re-derived, as a fixed-step simulator.

One rigid body (frame + rider + both wheels, lumped about their common mass centre **x**) on two
knife-edge contact points P_r, P_f that pivot on a level road; the traction resultants act at the
points T_i displaced by r_ti·sin φ along a₂ from P_i (toroidal crown, Fig. 18, eq. A.17). Wheel spin
is slaved to the forward speed, ω_i = ω − u/R_i b₂ (A.5). Frames as in :mod:`pipeline`: E = NED,
a = yawed (ψ about E₃-down), b = a rolled by φ about a₁ (b₁ forward, b₃ "down" in the wheel plane);
φ > 0 is right side down, so a right turn has ψ̇ > 0, φ > 0 and ω₃ = ψ̇ cos φ > 0.

State (10): x, y (rear contact point P_r, north/east), ψ, φ, u, v (velocity of P_r is u a₁ + v a₂),
ψ̇, φ̇, F_f, F_r (lateral tyre forces along a₂). Pitch θ ≡ 0.

Inputs (:class:`CDLFInputs`): forward forces S_f, S_r (along b₁, at T_i), vertical tyre moments
M_f, M_r (along a₃), and a **kinematic front steer angle δ**. The thesis uses F_f itself as a
control input; here F_f is a tyre state like F_r and the rider's "steering" δ only offsets the
front slip angle, α_f = δ − atan((v + pψ̇)/u). Steering geometry (trail, steer-axis tilt, force
rotation by δ, steer dynamics) is neglected, exactly as the thesis neglects steering; F_f keeps
the thesis's relaxation dynamics. In a steady turn δ ≈ (v + pψ̇)/u (the kinematic steer p/R,
4.5° at 9 m/s and ψ̇ = 0.5 rad/s) because camber thrust supplies most of the lateral force; in
the ±25° weave δ peaks at about 4.6°, still small enough for the small-angle force direction.

Derivation (done independently; checked offline with sympy from the vector definitions, and in
``tests/test_cdlf.py`` against numerical d/dt of the momenta)
-----------------------------------------------------------------------------------------------
Kinematics. x = P_r + b b₁ − h b₃, so in the a basis (c = cos φ, s = sin φ)

    ẋ = (u − hψ̇s) a₁ + (v + bψ̇ + hφ̇c) a₂ + hφ̇s a₃,
    ẍ = (u̇ − ψ̇v − bψ̇² − hψ̈s − 2hψ̇φ̇c) a₁
      + (v̇ + uψ̇ + bψ̈ + hφ̈c − hφ̇²s − hψ̇²s) a₂ + (hφ̈s + hφ̇²c) a₃          (= A.11, confirmed)

Linear momentum, F = mẍ with F = (S_f + S_r − F_a) a₁ + (F_f + F_r) a₂ + (mg − N_f − N_r) a₃
(drag F_a acts at x).                                                           (= A.12, confirmed)

Angular momentum about x: H = Jω − I_e u b₂ with J the lumped inertia about x
(J = [[J₁,0,J₄],[0,J₂,0],[J₄,0,J₃]] in b, *including* the wheels' transverse inertia) and
I_e = I_er/R_r + I_ef/R_f. Ḣ in b components:

    Ḣ₁ = J₁φ̈ + J₄cψ̈ + (J₃ − J₂)ψ̇²sc + I_e uψ̇c
    Ḣ₂ = J₂sψ̈ + J₄ψ̇²c² − J₄φ̇² + (J₁ + J₂ − J₃)ψ̇φ̇c − I_e u̇
    Ḣ₃ = J₄φ̈ + J₃cψ̈ − J₄ψ̇²sc + (J₂ − J₁ − J₃)ψ̇φ̇s − I_e uφ̇                  (= A.19, confirmed)

External moment about x, with k_r = −b b₁ + r_rt sc b₂ + (h − r_rt s²) b₃ and
k_f = (p − b) b₁ + r_ft sc b₂ + (h − r_ft s²) b₃ (= A.17), force (S, Fc − Ns, −Fs − Nc) in b:

    M₁ = Σ [(h − r_ti) N_i s − h F_i c]
    M₂ = Σ [S_i (h − r_ti s²) + x_i (F_i s + N_i c)] + (M_f + M_r) s
    M₃ = Σ [x_i (F_i c − N_i s) − S_i r_ti s c] + (M_f + M_r) c,  x_r = −b, x_f = p − b
                                                                                (= A.18, confirmed)
    M·a₃ = M_f + M_r − bF_r + (p − b)F_f + (h − r_t)(S_f + S_r) s     (common r_t; N_i drop out)

The six balances are linear in (u̇, v̇, ψ̈, φ̈, N_f, N_r); :func:`cdlf_rhs` solves them as a 6×6
system, which works for different front and rear crown radii. For a common r_t, eliminating
N_f + N_r with the a₃ balance (roll) and u̇ with the a₁ balance (vertical moment M·a₃ = Ḣ·a₃)
gives the reduced form the thesis calls A.22/A.23 (:func:`reduced_accelerations`):

    A₁₁ψ̈ + A₁₂φ̈ = B₁,   A₂₁ψ̈ + A₂₂φ̈ = B₂,   ψ̈ = (A₂₂B₁ − A₁₂B₂)/D,  φ̈ = (A₁₁B₂ − A₂₁B₁)/D,
    D = A₁₁A₂₂ − A₁₂A₂₁,
    A₁₁ = A₂₂ = J₄c,  A₁₂ = J₁ + mh(h − r_t)s²,  A₂₁ = J₂s² + J₃c² − hI_e s²,
    B₁ = −h(F_f + F_r)c + m(g − hφ̇²c)(h − r_t)s − (J₃ − J₂)ψ̇²sc − I_e uψ̇c,
    B₂ = M_f + M_r − bF_r + (p − b)F_f + (S_f + S_r)(h − r_t + I_e/m)s − (I_e/m)F_a s
         + J₄φ̇²s − 2(J₂ − J₃)ψ̇φ̇sc + I_e uφ̇c + I_e s(vψ̇ + bψ̇² + 2hψ̇φ̇c).

Then v̇ and u̇ follow from the a₂ and a₁ balances.

Differences between the printed Appendix A and this derivation
---------------------------------------------------------------
1. **A.7, b̈₃·b₃**: printed "−cot φ² − ψ̇² sin²φ"; correct is **−φ̇² − ψ̇² sin²φ** (OCR/typo of
   φ̇²; follows from differentiating ḃ₃ = ψ̇ sinφ b₁ − φ̇ b₂). b̈₁, b̈₂ and the rest of A.7 agree.
2. **A₁₁ = A₂₂ = J₄ cos φ is correct**, not a typo: the thesis labels the *off-diagonal* entries
   A₁₁ (ψ̈ in the roll balance) and A₂₂ (φ̈ in the vertical-moment balance), which are both J₄c;
   A₁₂ and A₂₁ are the diagonal inertias. A₁₂, A₂₁ and B₁ agree with the derivation.
3. **A.22 inverse**: printed [[−A₂₂, A₁₂], [−A₂₁, A₁₁]]/D. With the printed B₂ (see 4) the
   correct inverse is [[A₂₂, A₁₂], [−A₂₁, −A₁₁]]/D; with B₂ as derived here it is
   [[A₂₂, −A₁₂], [−A₂₁, A₁₁]]/D. Either way the printed ψ̈ row has the wrong sign relative to
   its φ̈ row (the printed ψ̈ is the negative of the true one when B₂ = 0).
4. **B₂ overall sign**: the printed B₂ is the *negative* of the right-hand side of
   A₂₁ψ̈ + A₂₂φ̈ = B₂ in every term except the two below (so it pairs with −(A₂₁ψ̈ + A₂₂φ̈)).
5. **B₂, J₄φ̇² sinφ term**: printed "+J₄φ̇² sinφ" has the same sign as in the derived B₂ while
   every other term is negated, so relative to the printed B₂ it should read **−J₄φ̇² sinφ**
   (it comes from −J₄φ̇² in Ḣ₂ projected on a₃).
6. **B₂, the "(J₂ − J₃)2ψ̇φ̇ sinφ cosφ" term** is right in magnitude (J₂ − J₁ − J₃ from Ḣ₃ and
   J₁ + J₂ − J₃ from Ḣ₂ combine to 2(J₂ − J₃)) and right in sign for the printed (negated) B₂;
   only the odd factor ordering looks suspicious.
7. **B₂, drag**: printed (S_r + S_f − F_a)(r_t − h − I_e/m) sinφ applies the lever arm (h − r_t)
   to F_a as well, i.e. treats drag as acting at the tyre points; A.12 and A.18 put F_a at x
   (no moment), which leaves only the −(I_e/m)F_a sinφ term from eliminating u̇. This module
   follows A.12/A.18.
8. **A.21 sign**: printed F = C₁λ + C₂φ with λ = atan(v/u). A tyre sliding right (v > 0) must be
   pushed left, so with C₁ > 0 the law is F = −C₁ atan(v_c/u) + C₂φ, written here as
   F_i = C₁ᵢα_i + C₂ᵢφ with α_r = −atan(v/u), α_f = δ − atan((v + pψ̇)/u) (slip of each contact
   point, not the one λ of A.21), and ((σ/u)Ḟ + F = C₁α + C₂φ per tyre).
9. **A.16 inertia**: the thesis writes J = J_F + J̃ but then uses Jω for the wheels too; here J is
   the lumped inertia of all three bodies and only the spin part −I_e u b₂ is added.
10. **A.18 and A.19** were confirmed term by term; A.11, A.12 and A.17 as well.

Energy. The model is not conservative when r_t ≠ 0: N_i acts at T_i, whose material point has
vertical velocity r_ti φ̇ sinφ, so N does power −Σ N_i r_ti φ̇ sinφ (this is how the crown
shortens the gravity lever arm to h − r_t while the kinematics keep h). The internal drive torque
that keeps the wheel spin at u/R also does work when u changes. :func:`simulate_cdlf` returns the
energies and the external power so the tests can check E − ∫P_ext dt for I_e = 0.

Parameters (:func:`gsxr_params`): Sharp–Evangelou–Limebeer (2004) Suzuki GSX-R1000 masses,
centres of mass, inertias and axle positions as transcribed in ``BPMinaker/EoM_samples``
``models/input_ex_GSXR.jl`` (Sharp, Evangelou & Limebeer 2004), lumped here into one rigid body with the steering
locked straight; crown radii 0.06 m front / 0.09 m rear (Cossalter & Lot 2002, §2c). The GSX-R
tyres are Magic-Formula fits with no linear coefficients in the reference, so the linear
cornering and camber stiffnesses are Sharp (1971)'s standard-machine values *normalised by
load* (C_f1/Z_f = 2512/226, C_f2/Z_f = 211/226, rear 3559/321, 298/321 per rad, §2a) times the
static loads of this machine, and the relaxation length is Sharp's σ = 0.8 ft. The CDLF paper's
own numbers were not recovered and are not used.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from pipeline.frames import G

# State indices.
X, Y, PSI, PHI, U, V, PSID, PHID, FF, FR = range(10)
STATE_NAMES = ("x", "y", "psi", "phi", "u", "v", "psi_dot", "phi_dot", "F_f", "F_r")


@dataclass(frozen=True)
class CDLFParams:
    """Lumped CDLF parameters (SI). b, h: mass centre ahead of / above the rear contact point;
    p: wheelbase; J₁..J₄: inertia about the mass centre in b (FRD, J₄ = J₁₃ tensor component);
    R_i: rolling radius r_i + r_ti; r_ti: crown radius; I_ei: wheel spin inertia; C1_i, C2_i:
    cornering and camber stiffness [N/rad]; sigma_i: relaxation length; drag: F_a = drag·u²."""

    m: float
    b: float
    h: float
    p: float
    J1: float
    J2: float
    J3: float
    J4: float
    R_r: float
    R_f: float
    r_rt: float
    r_ft: float
    I_er: float
    I_ef: float
    C1_r: float
    C2_r: float
    C1_f: float
    C2_f: float
    sigma_r: float
    sigma_f: float
    g: float = G
    drag: float = 0.0
    source: str = ""

    @property
    def I_e(self) -> float:
        """Gyroscopic coefficient I_er/R_r + I_ef/R_f (A.20)."""
        return self.I_er / self.R_r + self.I_ef / self.R_f

    @property
    def static_loads(self) -> tuple[float, float]:
        """Upright static normal loads (N_f, N_r) [N]."""
        w = self.m * self.g
        return w * self.b / self.p, w * (self.p - self.b) / self.p

    def with_(self, **changes) -> CDLFParams:
        """A copy with some fields changed (e.g. ``r_rt=0, r_ft=0`` for knife-edge tyres)."""
        return replace(self, **changes)


# Sharp (1971) standard machine, Appendix 3, per-load tyre coefficients.
_SHARP71_LOAD_F_LB = 226.0
_SHARP71_LOAD_R_LB = 17.0 * 14.5939 * G / 4.44822 - 226.0  # total weight (17 slug) − front
SHARP71_CORNERING_PER_LOAD = (2512.0 / _SHARP71_LOAD_F_LB, 3559.0 / _SHARP71_LOAD_R_LB)
SHARP71_CAMBER_PER_LOAD = (211.0 / _SHARP71_LOAD_F_LB, 298.0 / _SHARP71_LOAD_R_LB)
SHARP71_RELAXATION_M = 0.8 * 0.3048

# GSX-R1000 bodies (Sharp, Evangelou & Limebeer 2004, via BPMinaker/EoM_samples input_ex_GSXR.jl):
# name: (x forward from rear axle [m], z up [m], mass [kg], (Ixx, Iyy, Izz), Ixz product).
# EoM's inertia matrix puts −product off the diagonal in its z-up frame, so the FRD tensor
# component J₁₃ is +product.
_GSXR_BODIES = {
    "main frame": (0.6779, 0.4724, 165.13, (11.085, 22.013, 14.982), 3.691),
    "rider upper body": (0.415, 1.14, 33.68, (1.428, 1.347, 0.916), -0.443),
    "upper fork": (1.164, 0.77, 9.99, (1.341, 1.548, 0.4125), 0.0),
    "lower fork": (1.365, 0.324, 7.25, (0.0, 0.0, 0.0), 0.0),
    "swing arm": (0.196, 0.3113, 8.0, (0.02, 0.259, 0.259), 0.0),
    "front wheel": (1.410, 0.282, 11.9, (0.27, 0.484, 0.27), 0.0),
    "rear wheel": (0.0, 0.297, 14.7, (0.383, 0.638, 0.383), 0.0),
}


def gsxr_params(**overrides) -> CDLFParams:
    """The GSX-R1000 set lumped into the CDLF's one rigid body (see the module docstring)."""
    xs = np.array([v[0] for v in _GSXR_BODIES.values()])
    zs_up = np.array([v[1] for v in _GSXR_BODIES.values()])
    ms = np.array([v[2] for v in _GSXR_BODIES.values()])
    m = float(ms.sum())
    xg, zg = float(ms @ xs / m), float(ms @ zs_up / m)
    j = np.zeros((3, 3))
    for x, z, mi, (ixx, iyy, izz), ixz in _GSXR_BODIES.values():
        # Own inertia in FRD, then parallel axis with d = (x − xg, 0, −(z − zg)) in FRD.
        own = np.array([[ixx, 0.0, ixz], [0.0, iyy, 0.0], [ixz, 0.0, izz]])
        d = np.array([x - xg, 0.0, -(z - zg)])
        j += own + mi * (d @ d * np.eye(3) - np.outer(d, d))
    spin_f = _GSXR_BODIES["front wheel"][3][1]
    spin_r = _GSXR_BODIES["rear wheel"][3][1]
    p = _GSXR_BODIES["front wheel"][0] - _GSXR_BODIES["rear wheel"][0]
    R_f, R_r = _GSXR_BODIES["front wheel"][1], _GSXR_BODIES["rear wheel"][1]
    n_f, n_r = m * G * xg / p, m * G * (p - xg) / p
    base = CDLFParams(
        m=m,
        b=xg,
        h=zg,
        p=p,
        J1=float(j[0, 0]),
        J2=float(j[1, 1]),
        J3=float(j[2, 2]),
        J4=float(j[0, 2]),
        R_r=R_r,
        R_f=R_f,
        r_rt=0.09,
        r_ft=0.06,
        I_er=spin_r,
        I_ef=spin_f,
        C1_r=SHARP71_CORNERING_PER_LOAD[1] * n_r,
        C2_r=SHARP71_CAMBER_PER_LOAD[1] * n_r,
        C1_f=SHARP71_CORNERING_PER_LOAD[0] * n_f,
        C2_f=SHARP71_CAMBER_PER_LOAD[0] * n_f,
        sigma_r=SHARP71_RELAXATION_M,
        sigma_f=SHARP71_RELAXATION_M,
        source=(
            "GSX-R1000 (Sharp, Evangelou & Limebeer 2004, via BPMinaker/EoM_samples) lumped rigid, "
            "steering locked; crown radii 0.06/0.09 m (Cossalter & Lot 2002); linear tyre "
            "coefficients per unit load and relaxation length from Sharp (1971)"
        ),
    )
    return base.with_(**overrides) if overrides else base


class CDLFInputs(NamedTuple):
    """Control inputs: forward forces [N], kinematic front steer [rad], vertical tyre moments."""

    S_f: float = 0.0
    S_r: float = 0.0
    delta: float = 0.0
    M_f: float = 0.0
    M_r: float = 0.0


Controller = Callable[[float, NDArray[np.float64]], CDLFInputs]


def _frame_vectors(phi: float):
    """k_r, k_f (A.17) and the b-components of a₂ and a₃."""
    c, s = np.cos(phi), np.sin(phi)
    a2 = np.array([0.0, c, -s])
    a3 = np.array([0.0, s, c])
    return c, s, a2, a3


def _lever_arms(par: CDLFParams, phi: float) -> tuple[NDArray, NDArray]:
    s, c = np.sin(phi), np.cos(phi)
    k_r = np.array([-par.b, par.r_rt * s * c, par.h - par.r_rt * s * s])
    k_f = np.array([par.p - par.b, par.r_ft * s * c, par.h - par.r_ft * s * s])
    return k_r, k_f


def tyre_slip(par: CDLFParams, state: NDArray, delta: float) -> tuple[float, float]:
    """Slip angles (α_f, α_r) of the contact points; positive slip pushes the tyre to the right."""
    u, v, psid = state[U], state[V], state[PSID]
    return delta - np.arctan2(v + par.p * psid, u), -np.arctan2(v, u)


def _cross(a: NDArray, b: NDArray) -> NDArray:
    """a × b of two 3-vectors: numpy's own formula, each component one product minus another
    (so the same doubles as ``np.cross``), without its axis handling, which was 34 s of the
    58 s of a model_tracking job (360 000 calls in the weave's integration)."""
    a0, a1, a2 = a
    b0, b1, b2 = b
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def cdlf_rhs(
    par: CDLFParams, state: NDArray, inp: CDLFInputs, *, tyres: bool = True
) -> tuple[NDArray, dict]:
    """State derivative and auxiliary quantities (N_f, N_r, …) from the 6×6 Newton–Euler solve.

    ``tyres=False`` freezes the lateral forces at their current values (use F_f = F_r = 0 in the
    state for "tyre forces off").
    """
    psi, phi, u, v, psid, phid, ff, fr = state[PSI], state[PHI], *state[U:]
    m, b, h, jj1, jj2, jj3, jj4, ie = par.m, par.b, par.h, par.J1, par.J2, par.J3, par.J4, par.I_e
    c, s, a2, a3 = _frame_vectors(phi)
    k_r, k_f = _lever_arms(par, phi)
    f_a = par.drag * u * abs(u)
    # Unknowns z = (u̇, v̇, ψ̈, φ̈, N_f, N_r).
    a = np.zeros((6, 6))
    r = np.zeros(6)
    # Linear momentum along a₁, a₂, a₃ (A.12).
    a[0, [0, 2]] = m, -m * h * s
    r[0] = inp.S_f + inp.S_r - f_a + m * (psid * v + b * psid**2 + 2 * h * psid * phid * c)
    a[1, [1, 2, 3]] = m, m * b, m * h * c
    r[1] = ff + fr - m * (u * psid - h * phid**2 * s - h * psid**2 * s)
    a[2, [3, 4, 5]] = m * h * s, 1.0, 1.0
    r[2] = m * par.g - m * h * phid**2 * c
    # Angular momentum about x in b: Ḣ(z) − M(N) = M(known) − Ḣ(known).
    a[3:, 0] = [0.0, -ie, 0.0]
    a[3:, 2] = [jj4 * c, jj2 * s, jj3 * c]
    a[3:, 3] = [jj1, 0.0, jj4]
    a[3:, 4] = -_cross(k_f, -a3)
    a[3:, 5] = -_cross(k_r, -a3)
    h_known = np.array(
        [
            (jj3 - jj2) * psid**2 * s * c + ie * u * psid * c,
            jj4 * psid**2 * c * c - jj4 * phid**2 + (jj1 + jj2 - jj3) * psid * phid * c,
            -jj4 * psid**2 * s * c + (jj2 - jj1 - jj3) * psid * phid * s - ie * u * phid,
        ]
    )
    b1 = np.array([1.0, 0.0, 0.0])
    m_known = (
        _cross(k_f, inp.S_f * b1 + ff * a2)
        + _cross(k_r, inp.S_r * b1 + fr * a2)
        + (inp.M_f + inp.M_r) * a3
    )
    r[3:] = m_known - h_known
    ud, vd, psidd, phidd, n_f, n_r = np.linalg.solve(a, r)

    alpha_f, alpha_r = tyre_slip(par, state, inp.delta)
    uu = max(abs(u), 0.1)
    if tyres:
        dff = uu / par.sigma_f * (par.C1_f * alpha_f + par.C2_f * phi - ff)
        dfr = uu / par.sigma_r * (par.C1_r * alpha_r + par.C2_r * phi - fr)
    else:
        dff = dfr = 0.0
    cp, sp = np.cos(psi), np.sin(psi)
    d = np.array(
        [u * cp - v * sp, u * sp + v * cp, psid, phid, ud, vd, psidd, phidd, dff, dfr],
    )
    aux = {"N_f": n_f, "N_r": n_r, "alpha_f": alpha_f, "alpha_r": alpha_r, "F_a": f_a}
    return d, aux


def _a22_first_row(par: CDLFParams, state: NDArray) -> tuple[float, float, float, float, float]:
    """The mass matrix (a11, a12, a21, a22) of A.22/A.23 and the ψ̈-row right side b1, which the
    printed and the corrected forms share; they differ only in b2."""
    rt = par.r_rt
    phi, u, _, psid, phid, ff, fr = state[PHI], *state[U:]
    m, h, ie = par.m, par.h, par.I_e
    jj1, jj2, jj3, jj4 = par.J1, par.J2, par.J3, par.J4
    c, s = np.cos(phi), np.sin(phi)
    a11 = a22 = jj4 * c
    a12 = jj1 + m * h * s * s * (h - rt)
    a21 = jj2 * s * s + jj3 * c * c - h * ie * s * s
    b1 = (
        -h * (fr + ff) * c
        + m * (par.g - h * phid**2 * c) * s * (h - rt)
        - (jj3 - jj2) * psid**2 * s * c
        - u * ie * psid * c
    )
    return a11, a12, a21, a22, b1


def reduced_accelerations(par: CDLFParams, state: NDArray, inp: CDLFInputs) -> tuple[float, float]:
    """(ψ̈, φ̈) from the corrected closed form of A.22/A.23 (common crown radius only)."""
    if not np.isclose(par.r_rt, par.r_ft):
        raise ValueError("the closed form (A.22) needs r_rt == r_ft")
    a11, a12, a21, a22, b1 = _a22_first_row(par, state)
    rt = par.r_rt
    phi, u, v, psid, phid, ff, fr = state[PHI], *state[U:]
    m, b, h, p, ie = par.m, par.b, par.h, par.p, par.I_e
    jj2, jj3, jj4 = par.J2, par.J3, par.J4
    c, s = np.cos(phi), np.sin(phi)
    f_a = par.drag * u * abs(u)
    b2 = (
        inp.M_f
        + inp.M_r
        - b * fr
        + (p - b) * ff
        + (inp.S_r + inp.S_f) * (h - rt + ie / m) * s
        - ie / m * f_a * s
        + jj4 * phid**2 * s
        - 2 * (jj2 - jj3) * psid * phid * s * c
        + ie * u * phid * c
        + ie * s * (v * psid + b * psid**2 + 2 * h * psid * phid * c)
    )
    det = a11 * a22 - a12 * a21
    return (a22 * b1 - a12 * b2) / det, (a11 * b2 - a21 * b1) / det


def printed_a22_accelerations(
    par: CDLFParams, state: NDArray, inp: CDLFInputs
) -> tuple[float, float]:
    """(ψ̈, φ̈) exactly as A.22/A.23 are printed in the thesis (kept to document the typos)."""
    a11, a12, a21, a22, b1 = _a22_first_row(par, state)
    rt = par.r_rt
    phi, u, v, psid, phid, ff, fr = state[PHI], *state[U:]
    m, b, h, p, ie = par.m, par.b, par.h, par.p, par.I_e
    jj2, jj3, jj4 = par.J2, par.J3, par.J4
    c, s = np.cos(phi), np.sin(phi)
    f_a = par.drag * u * abs(u)
    b2 = (
        (inp.S_r + inp.S_f - f_a) * (rt - h - ie / m) * s
        + fr * b
        - ff * (p - b)
        + (jj2 - jj3) * 2 * psid * phid * s * c
        + jj4 * phid**2 * s
        - u * ie * phid * c
        - ie * s * (v * psid + b * psid**2 + 2 * h * psid * phid * c)
        - inp.M_f
        - inp.M_r
    )
    det = a11 * a22 - a12 * a21
    return (-a22 * b1 + a12 * b2) / det, (-a21 * b1 + a11 * b2) / det


def external_wrench(
    par: CDLFParams, state: NDArray, inp: CDLFInputs, aux: dict
) -> tuple[NDArray, NDArray]:
    """Net external force and moment about x, both in E (for checking F = Ġ and M = Ḣ)."""
    psi, phi = state[PSI], state[PHI]
    c, s, a2, a3 = _frame_vectors(phi)
    cp, sp = np.cos(psi), np.sin(psi)
    rot = np.array([[cp, sp, 0.0], [-c * sp, c * cp, s], [s * sp, -s * cp, c]])
    k_r, k_f = _lever_arms(par, phi)
    b1 = np.array([1.0, 0.0, 0.0])
    f_f = inp.S_f * b1 + state[FF] * a2 - aux["N_f"] * a3
    f_r = inp.S_r * b1 + state[FR] * a2 - aux["N_r"] * a3
    force = f_f + f_r - aux["F_a"] * b1 + par.m * par.g * a3
    moment = _cross(k_f, f_f) + _cross(k_r, f_r) + (inp.M_f + inp.M_r) * a3
    return rot.T @ force, rot.T @ moment


def body_rates(psid: NDArray, phi: NDArray, phid: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """ω₁, ω₂, ω₃ of A.4: ω = φ̇ b₁ + ψ̇ sinφ b₂ + ψ̇ cosφ b₃."""
    return phid, psid * np.sin(phi), psid * np.cos(phi)


def mechanics(par: CDLFParams, state: NDArray, inp: CDLFInputs, aux: dict, dstate: NDArray) -> dict:
    """Energies, momenta (E frame, about x), external power and drive-torque power at one state.

    ``p_ext`` is the power of the external forces on the frame material points at T_i (and of
    drag at x); ``p_drive`` is that of the internal wheel torques that keep the spin at u/R_i,
    τ_i = I_wi(ω̇₂ − u̇/R_i) − S_i(R_i − r_ti sin²φ), net of the S_i term that moving S_i from the
    wheel's to the frame's material point accounts for. d(ke + ke_spin + pe)/dt = p_ext + p_drive.
    """
    psi, phi, u, v, psid, phid, ff, fr = state[PSI], state[PHI], *state[U:]
    c, s, a2_b, a3_b = _frame_vectors(phi)
    cp, sp = np.cos(psi), np.sin(psi)
    # b-frame vectors in E (rows of A.3).
    rot = np.array([[cp, sp, 0.0], [-c * sp, c * cp, s], [s * sp, -s * cp, c]])
    om_b = np.array([phid, psid * s, psid * c])
    jb = np.array([[par.J1, 0.0, par.J4], [0.0, par.J2, 0.0], [par.J4, 0.0, par.J3]])
    h_b = jb @ om_b - par.I_e * u * np.array([0.0, 1.0, 0.0])
    # ẋ in a, then b components.
    xd_a = np.array([u - par.h * psid * s, v + par.b * psid + par.h * phid * c, par.h * phid * s])
    ra = np.array([[1.0, 0.0, 0.0], [0.0, c, s], [0.0, -s, c]])  # b_i in a
    xd_b = ra @ xd_a
    ke = 0.5 * par.m * xd_a @ xd_a + 0.5 * om_b @ jb @ om_b
    ke_spin = 0.5 * (par.I_er / par.R_r**2 + par.I_ef / par.R_f**2) * u**2 - par.I_e * u * om_b[1]
    pe = par.m * par.g * par.h * c  # mass centre height h cos φ
    k_r, k_f = _lever_arms(par, phi)
    b1 = np.array([1.0, 0.0, 0.0])
    power = 0.0
    for k, sf, f, n in ((k_r, inp.S_r, fr, aux["N_r"]), (k_f, inp.S_f, ff, aux["N_f"])):
        v_point = xd_b + _cross(om_b, k)  # velocity of the frame point at T_i
        power += (sf * b1 + f * a2_b - n * a3_b) @ v_point
    power += -aux["F_a"] * xd_b[0] + (inp.M_f + inp.M_r) * (a3_b @ om_b)
    ud, psidd = dstate[U], dstate[PSID]
    om2_dot = psidd * s + psid * phid * c
    p_drive = sum(
        (u / rr) * iw * (ud / rr - om2_dot) for iw, rr in ((par.I_er, par.R_r), (par.I_ef, par.R_f))
    )
    return {
        "ke": ke,
        "ke_spin": ke_spin,
        "pe": pe,
        "p_ext": power,
        "p_drive": p_drive,
        "p_normal_crown": -(aux["N_r"] * par.r_rt + aux["N_f"] * par.r_ft) * s * phid,
        "H": rot.T @ h_b,
        "G": par.m * (rot.T @ xd_b),
    }


def simulate_cdlf(
    params: CDLFParams,
    controller: Controller | None,
    t_end: float,
    dt: float,
    x0: NDArray | dict,
    *,
    tyres: bool = True,
) -> dict[str, NDArray]:
    """Fixed-step RK4 (inputs re-evaluated at every stage) from ``x0`` to ``t_end``.

    ``x0`` is a length-10 array in :data:`STATE_NAMES` order or a dict of some of those names
    (others zero). Returns the states, θ = 0, body rates ω₁..ω₃ (A.4), inputs, normal loads,
    slip angles, energies (``ke``, ``ke_spin``, ``pe``, ``energy`` = ke + ke_spin + pe), external
    power ``p_ext`` and drive-torque power ``p_drive`` with their running integrals ``w_ext``,
    ``w_drive``, the momenta ``H`` (about x) and ``G`` and the external ``F_ext``, ``M_ext``, all
    (n, 3) in E.
    """
    if isinstance(x0, dict):
        s0 = np.zeros(10)
        for k, val in x0.items():
            s0[STATE_NAMES.index(k)] = val
    else:
        s0 = np.asarray(x0, dtype=np.float64).copy()
    ctrl = controller if controller is not None else (lambda t, s: CDLFInputs())
    n = round(t_end / dt) + 1
    t = np.arange(n) * dt
    states = np.empty((n, 10))
    inputs = np.empty((n, 5))
    states[0] = s0

    def f(ti: float, si: NDArray) -> NDArray:
        return cdlf_rhs(params, si, CDLFInputs(*ctrl(ti, si)), tyres=tyres)[0]

    for i in range(n - 1):
        si, ti = states[i], t[i]
        k1 = f(ti, si)
        k2 = f(ti + dt / 2, si + dt / 2 * k1)
        k3 = f(ti + dt / 2, si + dt / 2 * k2)
        k4 = f(ti + dt, si + dt * k3)
        states[i + 1] = si + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    extra = {k: np.empty(n) for k in ("N_f", "N_r", "alpha_f", "alpha_r", "F_a")}
    mech = {k: np.empty(n) for k in ("ke", "ke_spin", "pe", "p_ext", "p_drive", "p_normal_crown")}
    hh, gg = np.empty((n, 3)), np.empty((n, 3))
    ff_e, mm_e = np.empty((n, 3)), np.empty((n, 3))
    for i in range(n):
        inp = CDLFInputs(*ctrl(t[i], states[i]))
        inputs[i] = inp
        di, aux = cdlf_rhs(params, states[i], inp, tyres=tyres)
        for k in extra:
            extra[k][i] = aux[k]
        mi = mechanics(params, states[i], inp, aux, di)
        for k in mech:
            mech[k][i] = mi[k]
        hh[i], gg[i] = mi["H"], mi["G"]
        ff_e[i], mm_e[i] = external_wrench(params, states[i], inp, aux)

    out: dict[str, NDArray] = {"t": t}
    for j, name in enumerate(STATE_NAMES):
        out[name] = states[:, j]
    out["theta"] = np.zeros(n)
    out["omega1"], out["omega2"], out["omega3"] = body_rates(
        out["psi_dot"], out["phi"], out["phi_dot"]
    )
    for j, name in enumerate(CDLFInputs._fields):
        out[name] = inputs[:, j]
    out.update(extra)
    out.update(mech)
    out["energy"] = mech["ke"] + mech["ke_spin"] + mech["pe"]
    for name in ("ext", "drive"):
        pw = mech[f"p_{name}"]
        w = np.zeros(n)
        w[1:] = np.cumsum(0.5 * (pw[1:] + pw[:-1]) * dt)
        out[f"w_{name}"] = w
    out["H"], out["G"] = hh, gg
    out["F_ext"], out["M_ext"] = ff_e, mm_e
    return out


# --------------------------------------------------------------------------------------------
# Steady turning
# --------------------------------------------------------------------------------------------


def steady_roll_common_crown(par: CDLFParams, u: float, psi_dot: float) -> float:
    """Equilibrium roll of a steady turn for a common crown radius r_t (roll balance B₁ = 0):

        m g (h − r_t) sin φ = [m h ψ̇ (u − h ψ̇ sin φ) + (J₃ − J₂) ψ̇² sin φ + I_e u ψ̇] cos φ,

    using F_f + F_r = m ψ̇ (u − h ψ̇ sin φ) from the a₂ balance. For J = I_e = r_t = 0 and
    h ψ̇ sin φ ≪ u this is the knife-edge tan φ = u ψ̇ / g; the crown radius scales it by
    h / (h − r_t) and the wheel gyroscopes add I_e u ψ̇ / (m g (h − r_t)).
    """
    from scipy.optimize import brentq

    if not np.isclose(par.r_rt, par.r_ft):
        raise ValueError("needs r_rt == r_ft; use steady_turn() otherwise")
    m, h, rt = par.m, par.h, par.r_rt

    def f(phi: float) -> float:
        s, c = np.sin(phi), np.cos(phi)
        lhs = m * par.g * (h - rt) * s
        rhs = (m * h * psi_dot * (u - h * psi_dot * s) + (par.J3 - par.J2) * psi_dot**2 * s) * c
        return lhs - rhs - par.I_e * u * psi_dot * c

    sign = np.sign(psi_dot) if psi_dot != 0 else 1.0
    return float(brentq(f, 0.0, sign * 1.4)) if psi_dot != 0 else 0.0


def steady_turn(par: CDLFParams, u: float, psi_dot: float) -> dict[str, float]:
    """Full steady-turn equilibrium of the model for given u and ψ̇ (S_f = M_f = M_r = 0).

    Solves u̇ = v̇ = ψ̈ = φ̈ = Ḟ_f = Ḟ_r = 0 for (φ, v, F_f, F_r, δ, S_r); works for different
    front and rear crown radii (the roll balance then needs the N_f/N_r split).
    """
    from scipy.optimize import fsolve

    m = par.m
    phi0 = np.arctan(u * psi_dot / par.g)
    fy = m * u * psi_dot
    n_f, n_r = par.static_loads
    z0 = np.array([phi0, 0.0, fy * n_f / (n_f + n_r), fy * n_r / (n_f + n_r), 0.0, 0.0])

    def state_inp(z):
        st = np.array([0.0, 0.0, 0.0, z[0], u, z[1], psi_dot, 0.0, z[2], z[3]])
        return st, CDLFInputs(S_f=0.0, S_r=z[5] * 1e3, delta=z[4])

    def res(z):
        st, inp = state_inp(z)
        d, _ = cdlf_rhs(par, st, inp)
        return [d[U], d[V], d[PSID], d[PHID], d[FF] / 1e3, d[FR] / 1e3]

    z, _info, ier, msg = fsolve(res, z0, full_output=True, xtol=1e-13)
    if ier != 1:
        raise RuntimeError(f"steady_turn did not converge: {msg}")
    st, inp = state_inp(z)
    _, aux = cdlf_rhs(par, st, inp)
    return {
        "phi": float(z[0]),
        "v": float(z[1]),
        "F_f": float(z[2]),
        "F_r": float(z[3]),
        "delta": float(z[4]),
        "S_r": float(inp.S_r),
        "N_f": float(aux["N_f"]),
        "N_r": float(aux["N_r"]),
        "phi_knife_edge": float(np.arctan(u * psi_dot / par.g)),
    }


# --------------------------------------------------------------------------------------------
# Rider: proportional roll and speed control
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RollSpeedController:
    """Proportional rider: δ = k_φ(φ − φ_ref) + k_φ̇(φ̇ − φ̇_ref), S_r = m k_u (u_ref − u), S_f = 0.

    Positive δ (steer right) pushes the front contact right, which rights a right lean
    (moment −h F cos φ), so the rider "steers into the lean": both gains are positive.
    ``roll_ref(t) -> (φ_ref, φ̇_ref)``.
    """

    roll_ref: Callable[[float], tuple[float, float]]
    m: float
    u_ref: float = 9.0
    k_phi: float = 3.0
    k_phid: float = 0.6
    k_u: float = 1.0

    def __call__(self, t: float, s: NDArray) -> CDLFInputs:
        phi_ref, phid_ref = self.roll_ref(t)
        delta = self.k_phi * (s[PHI] - phi_ref) + self.k_phid * (s[PHID] - phid_ref)
        return CDLFInputs(S_f=0.0, S_r=self.m * self.k_u * (self.u_ref - s[U]), delta=delta)


def weave_reference(
    amplitude: float = np.deg2rad(25.0), period: float = 5.0, ramp: float | None = None
) -> Callable[[float], tuple[float, float]]:
    """Sinusoidal roll reference φ_ref = r(t)·A sin(2πt/T) (the weave of thesis Fig. 5).

    r(t) = sin²(πt / 2t_r) for t < t_r (default t_r = T), then 1, so φ_ref and φ̇_ref start at
    zero and the rider does not kick the bars at t = 0.
    """
    w = 2 * np.pi / period
    t_r = period if ramp is None else ramp

    def ref(t: float) -> tuple[float, float]:
        if t_r > 0 and t < t_r:
            r = np.sin(0.5 * np.pi * t / t_r) ** 2
            rd = 0.5 * np.pi / t_r * np.sin(np.pi * t / t_r)
        else:
            r, rd = 1.0, 0.0
        return (
            amplitude * r * np.sin(w * t),
            amplitude * (rd * np.sin(w * t) + r * w * np.cos(w * t)),
        )

    return ref


def constant_reference(phi_ref: float) -> Callable[[float], tuple[float, float]]:
    """Hold a constant roll (a steady turn)."""
    return lambda t: (phi_ref, 0.0)


def weave_controller(
    params: CDLFParams,
    *,
    u_ref: float = 9.0,
    amplitude: float = np.deg2rad(25.0),
    period: float = 5.0,
) -> RollSpeedController:
    """The weaving manoeuvre of thesis Fig. 5: u ≈ 9 m/s, roll alternating to about ±25°."""
    return RollSpeedController(weave_reference(amplitude, period), m=params.m, u_ref=u_ref)
