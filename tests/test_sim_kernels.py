"""The simulator's compiled loops are the Python and numpy they replaced, bit for bit.

The rider loop (pipeline.sim.rider_loop) against its own source run by CPython, and the engine
harmonics (pipeline.sim.vibration_kernel) against the numpy expression, the wheel ticks' Newton
iteration (pipeline.sim.wheel_tick_kernel) against the array form on SciPy's PPoly, the speed
profile's passes (rider_loop.speed_limit_passes) against the Python loops they replaced.

numba compiles the same source CPython runs (``py_func``); without fastmath LLVM keeps IEEE
semantics (no FMA contraction, no reassociation), so both must agree exactly. A difference would
change every simulated log, and the campaign's results would no longer reproduce across a change
that was meant only to be faster.
"""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core.geometry import RoundedRectangle
from pipeline.sim import rider_loop
from pipeline.sim.route import block_route
from pipeline.sim.vehicle import RiderParams, VehicleParams, _ride, _schedule


def _inputs(dynamic: bool):
    survey = RoundedRectangle(167.0, 124.0, 7.3, 10.0)
    route = block_route(
        survey, "cw", laps=0.35, start_along_m=60.0, lane_offset_m=1.8,
        corner_radius_m=10.0, transition_m=6.0,
    )  # fmt: skip
    # A cambered, undulating road: the loop's camber terms and its feet-down branch at the rests.
    camber = np.deg2rad(2.0) * np.sin(route.s / 17.0)
    rider = RiderParams(rest_start_s=2.0, rest_end_s=2.0, heading_error_rad=0.01)
    t, _, speed = _schedule(route, rider, 1000.0)
    return t, speed, route, camber, VehicleParams(), rider, dynamic


@pytest.mark.parametrize("dynamic", [True, False])
def test_compiled_rider_loop_equals_python(dynamic: bool, monkeypatch) -> None:
    args = _inputs(dynamic)
    compiled = _ride(*args)
    monkeypatch.setattr(rider_loop, "ride_block", rider_loop.ride_block.py_func)
    python = _ride(*args)
    assert (
        compiled.keys()
        == python.keys()
        == ({"s", "ey", "epsi", "kappa", "lean"} if dynamic else {"s", "ey", "epsi", "kappa"})
    )
    for k in compiled:
        assert np.array_equal(compiled[k], python[k]), k
    # The run moved and leaned, so the comparison covered the loop's turning branches.
    assert compiled["s"][-1] > 50.0
    if dynamic:
        assert np.max(np.abs(compiled["lean"])) > np.deg2rad(10.0)


def test_blocks_carry_the_state(monkeypatch) -> None:
    """Integrated in blocks of 1000 steps, the loop is the loop integrated in blocks of 2¹⁶."""
    args = _inputs(True)
    whole = _ride(*args)
    calls = []
    original = rider_loop.ride_block

    def small_blocks(i0, i1, *rest):
        for a in range(i0, i1, 1000):
            calls.append(a)
            original(a, min(i1, a + 1000), *rest)

    monkeypatch.setattr(rider_loop, "ride_block", small_blocks)
    blocks = _ride(*args)
    assert len(calls) > 10
    for k in whole:
        assert np.array_equal(whole[k], blocks[k]), k


def test_compiled_engine_harmonics_equal_numpy(monkeypatch) -> None:
    from pipeline.sim import vibration

    rng = np.random.default_rng(3)
    # Idle, every gear and the shift points, and a stop; at 800 Hz the third harmonic passes
    # 0.45 fs above 3600 rpm and switches off.
    speed = np.concatenate([np.zeros(3000), np.linspace(0.0, 40.0, 20_000), np.full(5000, 12.0)])
    p = vibration.VibrationParams()
    out = {}
    for numpy_form in (True, False):
        monkeypatch.setattr(vibration, "_numpy_form", numpy_form)
        gen = vibration.VibrationStream(800.0, p, np.random.default_rng(rng.integers(1 << 30)))
        gen.ph0 = np.random.default_rng(5).uniform(0, 2 * np.pi, gen.ph0.shape)
        gen.rng = np.random.default_rng(9)
        out[numpy_form] = np.concatenate([gen.block(speed[:11_000]), gen.block(speed[11_000:])])
    assert np.array_equal(out[True], out[False])
    assert np.std(out[False][:, 5]) > 0.1  # the vertical accelerometer channel shakes


def _ticks_array_form(t, th, om, target, x, lo, hi, iterations=60):
    """The array form the compiled Newton loop replaced (pipeline.sim.wheel_sensor before #28)."""
    for _ in range(iterations):
        f = th(x) - target
        lo = np.where(f < 0, x, lo)
        hi = np.where(f >= 0, x, hi)
        d = om(x)
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = x - f / d
        bad = ~np.isfinite(xn) | (xn <= lo) | (xn >= hi)
        xn = np.where(bad, 0.5 * (lo + hi), xn)
        step = np.abs(xn - x)
        x = xn
        if step.max() < 1e-12:
            break
    return x


@pytest.mark.parametrize(("seed", "iterations"), [(0, 60), (1, 60), (2, 7), (3, 29)])
def test_compiled_wheel_tick_newton_equals_the_array_form(seed: int, iterations: int) -> None:
    """Ticks of a ride with rests at both ends (the rate is zero there: Newton's division by
    zero and its bisection fallback), on SciPy's PPoly and on the compiled evaluation.

    The compiled form steps each tick alone and works out the sweep count afterwards (the
    array form stops after 30 sweeps here); 7 and 29 cap the sweeps before that, so the ticks
    are taken mid-way down their brackets."""
    from pipeline.sim import wheel_sensor
    from pipeline.sim.wheel_tick_kernel import newton_crossings

    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 60.0, 0.001)
    v = np.clip(
        7 + 2 * np.sin(0.1 * t + seed) + 0.003 * rng.standard_normal(t.size).cumsum(), 0, None
    )
    v[:3000] = 0.0
    v[-2000:] = 0.0
    om = wheel_sensor._wheel_rate(t, v, 0.3 + 0.01 * np.cos(0.5 * t))
    th = om.antiderivative()
    knots = th(t)
    knots[0] = 0.0
    target = np.arange(1, int(knots[-1] / 0.13)) * 0.13
    k = np.clip(np.searchsorted(knots, target) - 1, 0, t.size - 2)
    lo, hi = t[k].copy(), t[k + 1].copy()
    x0 = lo + (target - knots[k]) / (knots[k + 1] - knots[k]) * (hi - lo)
    want = _ticks_array_form(t, th, om, target, x0.copy(), lo.copy(), hi.copy(), iterations)
    got = x0.copy()
    c_th, c_om = np.ascontiguousarray(th.c), np.ascontiguousarray(om.c)
    newton_crossings(t, c_th, c_om, target, got, lo, hi, k.astype(np.int64), iterations)
    assert target.size > 1000
    np.testing.assert_array_equal(got, want)
    if iterations == 60:
        # and the crossings are the wheel angle's: |θ(t_i) − target| far below one tick
        assert np.max(np.abs(th(got) - target)) < 1e-9
    with pytest.raises(ValueError, match="iterations"):
        newton_crossings(t, c_th, c_om, target, got, lo, hi, k.astype(np.int64), 63)


def _speed_passes_python(v: np.ndarray, ds: np.ndarray, acc: float, brk: float) -> np.ndarray:
    """The Python loops speed_profile ran before #28 (on lists of Python floats)."""
    import math

    ds_l, vl = ds.tolist(), v.tolist()
    for i in range(1, len(vl)):
        vl[i] = min(vl[i], math.sqrt(vl[i - 1] ** 2 + 2 * acc * ds_l[i - 1]))
    for i in range(len(vl) - 2, -1, -1):
        vl[i] = min(vl[i], math.sqrt(vl[i + 1] ** 2 + 2 * brk * ds_l[i]))
    return np.array(vl)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_speed_passes_equal_python(seed: int) -> None:
    # Cruise, curvature limits and stops on an uneven grid: the passes bind often both ways.
    rng = np.random.default_rng(seed)
    n = 40_000
    ds = rng.uniform(0.005, 0.05, n - 1)
    v = np.minimum(11.0, rng.uniform(2.0, 14.0, n))
    v[rng.integers(0, n, 12)] = 0.0
    v[0] = v[-1] = 0.0
    acc, brk = 1.5 + seed * 0.3, 3.0 + seed * 0.5
    want = _speed_passes_python(v, ds, acc, brk)
    got = v.copy()
    rider_loop.speed_limit_passes(got, ds, acc, brk, 2.0)
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
    assert (got <= v).all() and (np.diff(got**2) <= 2 * acc * ds * (1 + 1e-12) + 1e-12).all()
    # The literal exponent the kernel avoids: v * v is not always what CPython's v ** 2 gives.
    assert any(x * x != x**2 for x in want.tolist())


def test_speed_profile_is_the_python_passes() -> None:
    from pipeline.sim import vehicle

    route = _inputs(True)[2]
    rider = RiderParams(stops_m=(30.0,))
    k = np.abs(route.kappa)
    got = vehicle.speed_profile(route, rider)
    assert got[0] == 0.0 and got[-1] == 0.0 and got.max() <= rider.cruise_speed_mps
    win = max(1, round(5.0 / np.median(np.diff(route.s))))
    k_env = np.maximum.reduce([np.roll(k, j) for j in range(-win, win + 1, max(1, win // 10))])
    v = np.minimum(
        rider.cruise_speed_mps, np.sqrt(rider.max_lateral_accel_mps2 / np.maximum(k_env, 1e-9))
    )
    v[0] = v[-1] = 0.0
    v[min(int(np.searchsorted(route.s, 30.0)), v.size - 1)] = 0.0
    want = _speed_passes_python(v, np.diff(route.s), rider.accel_mps2, rider.brake_mps2)
    assert np.array_equal(got, want)
