"""Road roughness (ISO 8608:2016) belongs to the block: one periodic profile along its
centreline, the same on every lap (issue #16 item 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from pipeline.campaign import survey_from_config
from pipeline.sim.road import block_road, centreline_position, iso8608_periodic_profile
from pipeline.sim.route import RoutePath, add_wander, block_route

CLASS_A = 16e-6  # ISO 8608 class A, G_d(n₀) [m³] at n₀ = 0.1 cycle/m


@pytest.fixture(scope="module")
def survey():
    from pipeline.config import load_config

    cfg = load_config(Path(__file__).resolve().parents[1] / "config" / "config.yaml")
    return survey_from_config(cfg["survey"])


def _two_laps(survey, direction="cw", wander_m=0.0):
    route = block_route(
        survey,
        direction,
        laps=2.0,
        start_along_m=40.0,
        lane_offset_m=0.5,
        corner_radius_m=10.0,
        transition_m=4.0,
    )
    if wander_m > 0:
        route = add_wander(route, np.random.default_rng(3), wander_m, 60.0)
    return route


def test_periodic_profile_has_the_iso8608_psd() -> None:
    """Welch's PSD of one period of the profile, averaged over octave bands from 0.1 to
    3.2 cycle/m, is G_d(n₀)(n/n₀)^−2 within three standard errors of the estimate.

    Hann segments of 40.96 m with 50 % overlap over a 565 m period: K = 26 segments, ≈ 1.9 K
    equivalent degrees of freedom per frequency bin (Welch 1967, Hann at 50 % overlap), so a bin
    has relative standard error √(2/(1.9 K)) ≈ 0.2 and a band of B bins 0.2/√B (B = 4 in the
    lowest band, 0.1-0.2 cycle/m, so 3σ = 30 %; 2.5 % linear-interpolation loss at most below
    3.2 cycle/m, sinc⁴(nΔσ)). Hann leakage from the steep low end falls as n^−6 (negligible).
    """
    period = 565.0
    prof = iso8608_periodic_profile(period, np.random.default_rng(7), CLASS_A)
    ds = 0.01
    sigma = np.arange(0.0, period, ds)
    nper = 4096
    n, pxx = signal.welch(prof(sigma), fs=1.0 / ds, window="hann", nperseg=nper)
    k_seg = (sigma.size - nper) // (nper // 2) + 1
    rel_bin = np.sqrt(2.0 / (1.9 * k_seg))
    lo = 0.1
    while lo < 3.2:
        band = (n >= lo) & (n < 2 * lo)
        ratio = pxx[band].mean() / (CLASS_A * (n[band] / 0.1) ** -2).mean()
        tol = 3.0 * rel_bin / np.sqrt(band.sum()) + 0.025
        assert abs(ratio - 1.0) < tol, (lo, ratio, tol)
        lo *= 2
    # Nothing below n_min = 0.01 cycle/m or from n_max = 10 cycle/m on (one period's DFT).
    spec = np.fft.rfft(prof.z)
    nk = np.arange(spec.size) / period
    assert np.abs(spec[(nk > 0) & (nk < 0.01)]).max() < 1e-9 * np.abs(spec).max()
    assert np.abs(spec[nk >= 10.0]).max() < 1e-9 * np.abs(spec).max()


def test_profile_is_periodic_over_the_perimeter() -> None:
    prof = iso8608_periodic_profile(565.0, np.random.default_rng(1), CLASS_A)
    sigma = np.linspace(-3.0, 40.0, 2001)
    np.testing.assert_allclose(prof(sigma + 565.0), prof(sigma), atol=1e-12)
    np.testing.assert_allclose(prof(sigma - 2 * 565.0), prof(sigma), atol=1e-12)
    assert np.std(prof(sigma)) > 1e-3  # class A over 0.01-10 cycle/m: ≈ 4 mm rms


def test_roughness_is_a_function_of_position_on_the_block(survey) -> None:
    """A sample's roughness depends only on where it is: lap 2 alone, re-based to s = 0, sees
    exactly what it sees as the second lap of a two-lap route."""
    route = _two_laps(survey)
    road = block_road(route, "cw", survey, {}, np.random.default_rng(5))
    lap2 = route.s >= 0.5 * route.s[-1]
    part = RoutePath(
        route.s[lap2] - route.s[lap2][0],
        route.x[lap2],
        route.y[lap2],
        route.psi[lap2],
        route.kappa[lap2],
        route.side[lap2],
    )
    road2 = block_road(part, "cw", survey, {}, np.random.default_rng(5))
    np.testing.assert_array_equal(road2.roughness, road.roughness[lap2])


@pytest.mark.parametrize("wander_m", [0.0, 1.0])
def test_two_laps_see_the_same_road(survey, wander_m: float) -> None:
    """Lap 2's roughness against lap 1's at the same place on the centreline (σ): the same road
    to within the 0.05 m route sampling (rms slope ≈ √(4π² G_d(n₀) n₀² n_max) ≈ 0.008 times
    ≤ 0.025 m along: < 5 % of the 4 mm rms); the wander moves the rider across, not along, the
    road. A profile on the route's arc length (the former model) makes the laps uncorrelated:
    their difference is then ≈ √2 times the rms."""
    route = _two_laps(survey, wander_m=wander_m)
    road = block_road(route, "cw", survey, {}, np.random.default_rng(5))
    sigma, perimeter = centreline_position(route, survey)
    half = route.s[-1] / 2
    lap1 = (route.s > 1.0) & (route.s < half - 1.0)
    lap2 = (route.s > half + 1.0) & (route.s < route.s[-1] - 1.0)
    # Lap 1 as a function of σ (unwrapped: it passes the first corner once).
    s1 = np.unwrap(sigma[lap1], period=perimeter)
    order = np.argsort(s1)
    s1, z1 = s1[order], road.roughness[lap1][order]
    s2 = np.mod(sigma[lap2] - s1[0], perimeter) + s1[0]
    inside = (s2 > s1[0]) & (s2 < s1[-1])
    z2_from_lap1 = np.interp(s2[inside], s1, z1)
    rms = np.std(road.roughness)
    assert rms > 1e-3
    assert np.sqrt(np.mean((road.roughness[lap2][inside] - z2_from_lap1) ** 2)) < 0.05 * rms
    assert inside.sum() > 0.9 * lap2.sum()
    # The same comparison discriminates: a profile laid along the route's arc length fails it.
    along = iso8608_periodic_profile(route.s[-1] + 10.0, np.random.default_rng(5), CLASS_A)
    z_s = along(route.s)
    z2_s = np.interp(s2[inside], s1, z_s[lap1][order])
    assert np.sqrt(np.mean((z_s[lap2][inside] - z2_s) ** 2)) > 1.2 * np.std(z_s)
