"""Roll models of Appendix C / E.18 / toroidal tyres: each solves its own defining equation."""

import numpy as np
import pytest

from pipeline.core.roll import (
    ROLL_MODELS,
    RollDomainError,
    roll_arctan,
    roll_avery,
    roll_integrated,
    roll_model,
    roll_pendulum,
    roll_slab,
    roll_toroidal,
)
from pipeline.frames import G
from pipeline.sim.vehicle import roll_steady_toroidal

H, T_CROWN = 0.55, 0.075  # CoM height, crown radius [m]
R_AVERY, L_AVERY = 0.07, 0.55


def _residual(name: str, u, w, phi):
    """Defining equation of each model, written as residual = 0."""
    c = u * w / G
    if name == "pendulum":
        return np.sin(phi) - 1.1 * c
    if name.startswith("slab"):
        k = 0.05 if name == "slab+" else -0.05
        return np.sin(phi) - c - w**2 * k * np.tan(phi)  # C.8
    if name == "avery":
        return np.sin(phi) - c * (1 + R_AVERY / (L_AVERY * np.cos(phi)))  # C.10
    if name == "arctan":
        return np.tan(phi) - u * (w / np.cos(phi)) / G  # E.18 with ψ̇ = ω sec φ
    if name == "toroidal":
        psi_dot = w / np.cos(phi)
        return phi - roll_steady_toroidal(u * psi_dot, H, T_CROWN)
    raise AssertionError(name)


def _solve(name, u, w, max_roll=None):
    if name == "pendulum":
        return roll_pendulum(u, w, 1.1, max_roll=max_roll)
    if name == "slab+":
        return roll_slab(u, w, 0.05, max_roll=max_roll)
    if name == "slab-":
        return roll_slab(u, w, -0.05, max_roll=max_roll)
    if name == "avery":
        return roll_avery(u, w, R_AVERY, L_AVERY, max_roll=max_roll)
    if name == "arctan":
        return roll_arctan(u, w, max_roll=max_roll)
    if name == "toroidal":
        return roll_toroidal(u, w, H, T_CROWN, max_roll=max_roll)
    raise AssertionError(name)


MODELS = ["pendulum", "slab+", "slab-", "avery", "arctan", "toroidal"]


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(7)
    u = rng.uniform(0, 20, 4000)
    w = rng.uniform(-0.8, 0.8, 4000)
    # |uω/g| < 0.6 lies inside every model's domain with these parameters (peaks: pendulum 1/1.1,
    # slab(k=0.05) ≥ 0.85, avery ≈ 0.70, toroidal ≈ 0.66); the rest is used for domain tests.
    keep = np.abs(u * w / G) < 0.6
    return u[keep], w[keep]


@pytest.mark.parametrize("name", MODELS)
def test_model_solves_its_equation(name, samples):
    u, w = samples
    phi, n = _solve(name, u, w)
    assert n == 0
    assert np.all(np.abs(phi) < np.pi / 2)
    assert np.max(np.abs(_residual(name, u, w, phi))) < 1e-9


@pytest.mark.parametrize("name", MODELS)
def test_sign_symmetry_and_turn_sign(name, samples):
    u, w = samples
    phi_p, _ = _solve(name, u, w)
    phi_m, _ = _solve(name, u, -w)
    np.testing.assert_array_equal(phi_m, -phi_p)
    moving = (u > 0.5) & (np.abs(w) > 1e-3)
    assert np.all(np.sign(phi_p[moving]) == np.sign(w[moving]))  # right turn leans right


@pytest.mark.parametrize(
    ("name", "u", "w"),
    [
        ("pendulum", 20.0, 0.45),  # λuω/g = 1.01
        ("slab+", 20.0, 0.5),  # uω/g = 1.02 > C.8 branch peak ≈ 0.92 at ω = 0.5
        ("avery", 15.0, 0.5),  # uω/g = 0.76 > peak ≈ 0.70
        ("arctan", 20.0, 0.5),  # uω/g = 1.02: tan φ = uω sec φ / g has no root
        ("toroidal", 15.0, 0.6),  # uω/g = 0.92 > peak ≈ 0.66
    ],
)
def test_fails_clearly_outside_domain(name, u, w):
    uu, ww = np.array([5.0, u, 1.0]), np.array([0.1, w, 0.1])
    with pytest.raises(RollDomainError, match="sample 1"):
        _solve(name, uu, ww)
    # With max_roll the sample is clipped, counted, and keeps its sign.
    lim = np.deg2rad(60)
    phi, n = _solve(name, uu, -ww, max_roll=lim)
    assert n == 1
    assert -lim <= phi[1] < 0
    np.testing.assert_allclose(phi[[0, 2]], _solve(name, uu[[0, 2]], -ww[[0, 2]])[0])


def test_clip_counts_roots_beyond_max_roll():
    u, w = np.array([10.0, 10.0]), np.array([0.1, 0.55])  # 5.8° and about 35–40°
    for name in MODELS:
        phi, n = _solve(name, u, w, max_roll=np.deg2rad(30))
        assert n == 1, name
        assert phi[1] == pytest.approx(np.deg2rad(30)), name


def test_limits_recover_the_pendulum(samples):
    u, w = samples
    ref, _ = roll_pendulum(u, w, 1.0)
    errs = {}
    for eps in (1e-3, 1e-4):
        errs[("avery", eps)] = np.max(np.abs(roll_avery(u, w, eps, L_AVERY)[0] - ref))
        errs[("slab", eps)] = np.max(np.abs(roll_slab(u, w, eps)[0] - ref))
        errs[("toroidal", eps)] = np.max(np.abs(roll_toroidal(u, w, H, eps)[0] - ref))
    for m in ("avery", "slab", "toroidal"):
        assert errs[(m, 1e-4)] < 1e-3, m
        # First-order convergence: 10× smaller parameter, ≈10× smaller difference.
        assert 8 < errs[(m, 1e-3)] / errs[(m, 1e-4)] < 12, m
    np.testing.assert_allclose(roll_slab(u, w, 0.0)[0], ref, atol=1e-14)
    np.testing.assert_allclose(roll_avery(u, w, 0.0, L_AVERY)[0], ref, atol=1e-14)
    np.testing.assert_allclose(roll_toroidal(u, w, H, 0.0)[0], ref, atol=1e-14)
    np.testing.assert_allclose(roll_arctan(u, w)[0], ref, atol=0)


def test_toroidal_inverts_the_simulators_steady_turn():
    v = np.repeat(np.linspace(1.0, 20.0, 20), 33)
    a_y = np.tile(np.linspace(-0.8 * G, 0.8 * G, 33), 20)
    psi_dot = a_y / v  # steady turn: lateral acceleration vψ̇
    phi = roll_steady_toroidal(a_y, H, T_CROWN)
    omega = psi_dot * np.cos(phi)  # what the frame-fixed gyro reads
    est, n = roll_toroidal(v, omega, H, T_CROWN)
    assert n == 0
    np.testing.assert_allclose(est, phi, atol=1e-12)


def test_toroidal_needs_more_lean_than_the_pendulum():
    phi_t, _ = roll_toroidal(np.array([10.0]), np.array([0.3]), H, T_CROWN)
    phi_p, _ = roll_pendulum(np.array([10.0]), np.array([0.3]))
    assert phi_t[0] > phi_p[0]


def test_roll_integrated_is_the_integral_of_the_roll_rate():
    t_ns = np.arange(2001, dtype=np.int64) * 1_000_000  # 1 kHz, 2 s
    t = t_ns * 1e-9
    phi, n = roll_integrated(t_ns, 0.4 * np.cos(2 * t), phi0=0.1)
    assert n == 0
    np.testing.assert_allclose(phi, 0.1 + 0.2 * np.sin(2 * t), atol=1e-6)  # trapezoid O(dt²)
    phi_c, _ = roll_integrated(t_ns, np.full(t.size, 0.05))
    np.testing.assert_allclose(phi_c, 0.05 * t, atol=1e-15)


def test_registry_dispatch():
    u, w = np.array([8.0, 12.0]), np.array([0.2, -0.3])
    assert set(ROLL_MODELS) == {"pendulum", "slab", "avery", "arctan", "toroidal"}
    cases = {
        "pendulum": ({"lam": 1.1}, roll_pendulum(u, w, 1.1)),
        "slab": ({"k": 0.02}, roll_slab(u, w, 0.02)),
        "avery": ({"r": 0.07, "l": 0.55}, roll_avery(u, w, 0.07, 0.55)),
        "arctan": ({}, roll_arctan(u, w)),
        "toroidal": ({"h": H, "t": T_CROWN}, roll_toroidal(u, w, H, T_CROWN)),
    }
    for name, (params, (ref, _)) in cases.items():
        phi, n = roll_model(name, u, w, params, max_roll=None)
        np.testing.assert_array_equal(phi, ref)
        assert n == 0
    with pytest.raises(ValueError, match="unknown roll model"):
        roll_model("bogus", u, w, {}, max_roll=None)
    with pytest.raises(ValueError, match="bad parameters"):
        roll_model("avery", u, w, {"r": 0.07}, max_roll=None)


def test_nan_propagates_without_error():
    phi, n = roll_toroidal(np.array([np.nan, 5.0]), np.array([0.1, 0.1]), H, T_CROWN)
    assert np.isnan(phi[0]) and np.isfinite(phi[1]) and n == 0
