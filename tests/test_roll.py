"""Roll from the pendulum model, eq. 2 / C.3."""

import numpy as np
import pytest

from pipeline.core.roll import RollDomainError, roll_pendulum
from pipeline.frames import G


def test_pendulum_solves_its_equation():
    rng = np.random.default_rng(1)
    u = rng.uniform(0, 15, 1000)
    w = rng.uniform(-0.6, 0.6, 1000)
    lam = 1.1
    keep = np.abs(lam * u * w / G) < 0.99
    phi, n = roll_pendulum(u[keep], w[keep], lam)
    assert n == 0
    np.testing.assert_allclose(np.sin(phi), lam * u[keep] * w[keep] / G, atol=1e-12)


def test_pendulum_signs_follow_the_turn():
    phi, _ = roll_pendulum(np.array([7.0, 7.0]), np.array([0.3, -0.3]))
    assert phi[0] > 0 > phi[1]  # right turn leans right (positive)
    assert phi[0] == pytest.approx(np.arcsin(7.0 * 0.3 / G))


def test_pendulum_domain_error_names_sample():
    with pytest.raises(RollDomainError, match="sample 1"):
        roll_pendulum(np.array([1.0, 20.0]), np.array([0.1, 0.6]), 1.0)


def test_pendulum_clip_counts():
    phi, n = roll_pendulum(
        np.array([1.0, 20.0]), np.array([0.1, 0.6]), 1.0, max_roll=np.deg2rad(60)
    )
    assert n == 1
    assert phi[1] == pytest.approx(np.deg2rad(60))
