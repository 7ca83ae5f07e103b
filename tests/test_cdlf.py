"""The CDLF model (Appendix A, re-derived): conservation laws, steady turn, weave, Fig. 5 tracking."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from pipeline.sim import cdlf
from pipeline.sim.cdlf import (
    PHI,
    CDLFInputs,
    RollSpeedController,
    cdlf_rhs,
    constant_reference,
    gsxr_params,
    printed_a22_accelerations,
    reduced_accelerations,
    simulate_cdlf,
    steady_roll_common_crown,
    steady_turn,
)
from pipeline.sim.tracking import track_cdlf_weave

PAR = gsxr_params()
FALL0 = {"u": 9.0, "phi": np.deg2rad(5.0), "psi_dot": 0.3, "phi_dot": 0.1}


def _random_states(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        st = np.array(
            [
                0.0,
                0.0,
                rng.uniform(-3, 3),
                rng.uniform(-0.7, 0.7),
                rng.uniform(3, 15),
                rng.uniform(-1, 1),
                rng.uniform(-1, 1),
                rng.uniform(-2, 2),
                rng.uniform(-800, 800),
                rng.uniform(-800, 800),
            ]
        )
        inp = CDLFInputs(*rng.uniform(-200, 200, 2), 0.0, *rng.uniform(-10, 10, 2))
        yield st, inp


@pytest.fixture(scope="module")
def weave():
    return track_cdlf_weave()


def test_parameter_set_is_the_documented_one():
    assert PAR.m == pytest.approx(250.65)
    assert 0.6 < PAR.b < 0.7 and 0.5 < PAR.h < 0.6 and PAR.p == pytest.approx(1.41)
    assert (PAR.r_ft, PAR.r_rt) == (0.06, 0.09)
    assert PAR.sigma_r == pytest.approx(0.24384)
    n_f, _ = PAR.static_loads
    assert PAR.C1_f / n_f == pytest.approx(2512 / 226) and PAR.C2_f / n_f == pytest.approx(
        211 / 226
    )
    assert "GSX-R1000" in PAR.source and "Sharp (1971)" in PAR.source


def test_shipped_code_does_not_import_sympy():
    for mod in (cdlf, __import__("pipeline.sim.tracking", fromlist=["x"])):
        tree = ast.parse(Path(mod.__file__).read_text())
        names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert not any(str(x).startswith("sympy") for x in names)


def test_reduced_closed_form_matches_newton_euler_solve():
    par = PAR.with_(r_ft=0.075, r_rt=0.075)
    for st, inp in _random_states(20):
        d, _ = cdlf_rhs(par, st, inp)
        np.testing.assert_allclose(reduced_accelerations(par, st, inp), d[6:8], rtol=1e-10)


def test_printed_a22_disagrees_and_its_psi_row_has_the_wrong_sign():
    par = PAR.with_(r_ft=0.075, r_rt=0.075)
    st, inp = next(_random_states(1, seed=3))
    d, _ = cdlf_rhs(par, st, inp)
    assert not np.allclose(printed_a22_accelerations(par, st, inp), d[6:8], rtol=1e-3)
    # With B₂ = 0 in both forms (no gyroscopes, no inputs, φ̇ = 0, (p − b)F_f = bF_r) the printed
    # φ̈ is right and the printed ψ̈ is exactly the negative of the true one.
    par0 = par.with_(I_er=0.0, I_ef=0.0)
    st0 = st.copy()
    st0[7] = 0.0
    st0[8] = par0.b * st0[9] / (par0.p - par0.b)
    psidd, phidd = reduced_accelerations(par0, st0, CDLFInputs())
    psidd_p, phidd_p = printed_a22_accelerations(par0, st0, CDLFInputs())
    assert phidd_p == pytest.approx(phidd, rel=1e-12)
    assert abs(psidd) > 1e-3
    assert psidd_p == pytest.approx(-psidd, rel=1e-12)


def test_energy_conserved_knife_edge_no_forces_but_gravity_and_support():
    par = PAR.with_(r_rt=0.0, r_ft=0.0, I_er=0.0, I_ef=0.0)
    out = simulate_cdlf(par, None, 0.5, 1e-3, FALL0, tyres=False)
    assert np.rad2deg(out["phi"][-1]) > 30  # it really falls
    e = out["energy"]
    drift = np.max(np.abs(e - e[0]))
    assert drift < 1e-4  # J, of E ≈ 1.1e4 J (RK4 at 1 ms)
    assert np.max(np.abs(out["p_ext"])) < 1e-6  # the support does no work on a pivot


def test_work_energy_identity_with_crown_and_wheel_spin():
    out = simulate_cdlf(PAR, None, 0.5, 1e-3, FALL0, tyres=False)
    e = out["energy"]
    # The crown makes the support do work (−N r_t φ̇ sin φ), so E alone is *not* conserved …
    assert np.max(np.abs(e - e[0])) > 10.0
    # … but E − ∫(P_ext + P_drive) dt is, to the accuracy of the trapezoidal work integral.
    residual = e - e[0] - out["w_ext"] - out["w_drive"]
    assert np.max(np.abs(residual)) < 0.01


def test_horizontal_momentum_and_vertical_angular_momentum_conserved_without_tyre_forces():
    out = simulate_cdlf(PAR, None, 0.5, 1e-3, FALL0, tyres=False)
    g_xy = out["G"][:, :2]
    assert np.max(np.abs(g_xy - g_xy[0])) < 1e-5 * np.abs(g_xy[0]).max()
    h_z = out["H"][:, 2]  # E₃ component about the mass centre: no vertical moment acts
    assert np.max(np.abs(h_z - h_z[0])) < 1e-6 * max(1.0, abs(h_z[0]))


def test_momentum_balances_hold_along_the_weave(weave):
    sim = weave["sim"]
    dt = sim["t"][1] - sim["t"][0]
    for mom, wrench in (("G", "F_ext"), ("H", "M_ext")):
        rate = (sim[mom][2:] - sim[mom][:-2]) / (2 * dt)
        ref = sim[wrench][1:-1]
        scale = np.abs(ref).max()
        assert np.max(np.abs(rate - ref)) < 1e-3 * scale, mom


def test_steady_turn_reaches_the_equilibrium_roll_of_the_equations():
    ctrl = RollSpeedController(constant_reference(np.deg2rad(20.0)), m=PAR.m)
    out = simulate_cdlf(PAR, ctrl, 20.0, 4e-3, {"u": 9.0})
    assert np.ptp(out["psi_dot"][-250:]) < 1e-6  # steady
    u, psid = out["u"][-1], out["psi_dot"][-1]
    expected = steady_turn(PAR, u, psid)
    err = np.rad2deg(abs(out["phi"][-1] - expected["phi"]))
    assert err < 0.5
    assert err < 1e-6  # in fact to solver precision
    # The crown radius and wheel gyroscopes lean it further than the knife-edge tan φ = uψ̇/g.
    assert np.rad2deg(expected["phi"] - expected["phi_knife_edge"]) > 2.0


def test_closed_form_steady_roll():
    par = PAR.with_(r_ft=0.075, r_rt=0.075)
    for u, psid in ((9.0, 0.5), (15.0, -0.3)):
        assert steady_turn(par, u, psid)["phi"] == pytest.approx(
            steady_roll_common_crown(par, u, psid), abs=1e-9
        )
    # Point mass on knife edges: tan φ = ψ̇ (u − h ψ̇ sin φ) / g (speed of the mass centre).
    pm = par.with_(r_ft=0.0, r_rt=0.0, J1=0.0, J2=0.0, J3=0.0, J4=0.0, I_er=0.0, I_ef=0.0)
    phi = steady_roll_common_crown(pm, 9.0, 0.5)
    assert np.tan(phi) == pytest.approx(0.5 * (9.0 - pm.h * 0.5 * np.sin(phi)) / pm.g, rel=1e-12)


def test_weave_roll_peaks_and_speed(weave):
    t, phi = weave["t"], np.rad2deg(weave["phi_true"])
    late = t > 5.0  # after the amplitude ramp
    assert 22.0 <= phi[late].max() <= 28.0
    assert -28.0 <= phi[late].min() <= -22.0
    assert np.all(np.abs(weave["u"] - 9.0) < 0.3)
    assert np.rad2deg(np.abs(weave["sim"]["delta"]).max()) < 6.0  # small kinematic steer


def test_right_turn_signs():
    ctrl = RollSpeedController(constant_reference(np.deg2rad(15.0)), m=PAR.m)
    out = simulate_cdlf(PAR, ctrl, 6.0, 4e-3, {"u": 9.0})
    end = slice(-100, None)
    assert np.all(out["phi"][end] > 0)
    assert np.all(out["psi_dot"][end] > 0)
    assert np.all(out["omega3"][end] > 0)
    np.testing.assert_allclose(out["omega3"], out["psi_dot"] * np.cos(out["phi"]))
    assert out["y"][-1] > 0  # heading north, a right turn curves east
    assert np.all(out["theta"] == 0)


def test_basic_algorithm_tracks_the_weave(weave):
    assert weave["distance"] > 250
    for lam in (1.0, 1.1):
        e = weave["est"][lam]
        assert e["pos_err"][0] == 0.0
        assert e["max_pos_err"] < 0.01 * weave["distance"]
        assert len(e["x"]) == len(weave["x_true"])
    assert weave["est"][1.0]["max_pos_err"] < 0.5


def test_phi_index_is_roll():
    assert cdlf.STATE_NAMES[PHI] == "phi"
