"""The rider + lean EOM + Frenet path loop of :func:`pipeline.sim.vehicle.simulate_truth`, compiled.

The loop is sequential (each step's lean, steer and path state feed the next), so numpy cannot
vectorise it; in CPython it was 2.6 s of a 2.7 s simulated run and most of the λ study's and the
test suite's time. It is the same arithmetic as the Python it replaced, operation for operation
(no fastmath, no reassociation: LLVM does not contract a·b + c into an FMA without it), so the
truth is bit-identical; ``tests/test_sim_kernels.py`` runs the compiled kernel against its own
``py_func`` (the same source in CPython) and asserts equality.

Imported only by :func:`pipeline.sim.vehicle._ride` and its speed schedule when a run is
simulated: importing numba is about 0.2 s of a job's start-up that the stages which never
simulate should not pay.

The equations are those of :mod:`pipeline.sim.vehicle` (its module docstring: eqs. (1), (2) and
the rider): this module holds the loops only (also the speed schedule's two passes,
:func:`speed_limit_passes`).
"""

from __future__ import annotations

import math

import numpy as np

from pipeline.jit import numba

#: The state carried from one block of steps to the next (see :func:`ride_block`).
STATE = ("s", "ey", "ep", "phi", "phid", "kap", "x_cmd")


@numba.njit(inline="always")
def _lookup(arr, s, ds, last):  # linear interpolation on the uniform arc-length grid
    x = s / ds
    i = int(x)
    if i >= last:
        return arr[last]
    if i < 0:
        return arr[0]
    f = x - i
    return arr[i] + f * (arr[i + 1] - arr[i])


@numba.njit(inline="always")
def steady_roll(a, c, g, l_, e, tc):
    """Inverse of (1)'s equilibrium, from the normal: the roll relative to the road normal that
    balances a lateral acceleration ``a`` on camber ``c``."""
    nn = g * math.cos(c) + a * math.sin(c)
    aa = a * math.cos(c) - g * math.sin(c)
    return math.atan2(aa * (l_ + e), nn * l_) + math.asin(
        aa * tc / math.hypot(nn * l_, aa * (l_ + e))
    )


@numba.njit(cache=True, nogil=True)
def ride_block(
    i0, i1, spd, kap_g, cam_g, ds, state, consts, dynamic, out_s, out_ey, out_ep, out_phi, out_kap
):
    """Steps ``i0`` to ``i1`` of the loop (semi-implicit Euler at the truth rate).

    ``state`` (float64[7], :data:`STATE`) is read and updated in place, so a run integrated in
    blocks is the run integrated in one; ``consts`` is :func:`loop_constants`' array.
    """
    dt, g, l_, k2, e, dj, b_cg, tc, c1, c2, ky, kv, tp, kmax, tau_s, v_feet = consts
    last = kap_g.size - 1
    n = spd.size
    s, ey, ep, phi, phid, kap, x_cmd = state
    for i in range(i0, i1):
        u = spd[i]
        u_next = spd[i + 1] if i + 1 < n else u
        kr = _lookup(kap_g, s, ds, last)
        c = _lookup(cam_g, s, ds, last)
        out_s[i], out_ey[i], out_ep[i], out_kap[i] = s, ey, ep, kap
        a = u * u * kap  # the rear contact path's lateral acceleration this step, uψ̇
        sd = u * math.cos(ep) / (1.0 - kr * ey)
        if dynamic:  # the errors of P, b ahead: e_y + b sin e_ψ and its rate
            ey_p = ey + b_cg * math.sin(ep)
            ey_p_dot = u * math.sin(ep) + b_cg * math.cos(ep) * (u * kap - kr * sd)
            a_d = u * u * _lookup(kap_g, s + b_cg + u * tp, ds, last) - ky * ey_p - kv * ey_p_dot
        else:
            a_d = u * u * _lookup(kap_g, s, ds, last) - ky * ey - kv * u * math.sin(ep)
        phr = phi - c
        lean_eom = dynamic and u >= v_feet
        sp = 0.0
        cp = 1.0
        if lean_eom:
            # Inner loop: lean towards the steady lean a_d needs (counter-steering): the drive
            # of (1) wanted, P's lateral acceleration.
            sp, cp = math.sin(phr), math.cos(phr)
            phr_d = steady_roll(a_d, c, g, l_, e, tc)
            nd = g * math.cos(c) + a_d * math.sin(c)
            a_eq = nd * l_ * sp / (tc + (l_ + e) * cp)
            target = (a_eq + c1 * (phr - phr_d) + c2 * phid + g * math.sin(c)) / math.cos(c)
        else:  # kinematic steering (lean_dynamics off, or feet down)
            target = a_d
        if dynamic and b_cg > 0.0:
            # The steering gets x_cmd, the target's first-order lag over b/u, so that
            # x + (b/u)ẋ (P's a + bψ̈ for a rear path following x) is the target; feet down
            # too (rate floored at the feet-down speed), so the command is continuous when the
            # feet go down or up and the lever term has no step there.
            k_cmd = x_cmd / max(u * u, 0.25)
            x_cmd += (dt * max(u, v_feet) / b_cg) * (target - x_cmd)
        else:
            k_cmd = target / max(u * u, 0.25)
        k_cmd = min(max(k_cmd, -kmax), kmax)
        kap_next = kap + dt * (k_cmd - kap) / tau_s
        if dynamic:
            out_phi[i] = phi
            if lean_eom:
                # P's lateral acceleration a + bψ̈ (eq. 2): ψ̈ = d(uκ)/dt over this step, the
                # increment of the integrated yaw rate uκ (no differencing of the route).
                psdd = (u_next * kap_next - u * kap) / dt
                a_p = a + b_cg * psdd
                w2 = (u * kap) ** 2  # ψ̇²
                a_g = a_p - w2 * (tc * math.sin(c) + l_ * math.sin(phi))
                nn = g * math.cos(c) + a_g * math.sin(c)
                aa = a_g * math.cos(c) - g * math.sin(c)
                phdd = (  # eq. (1)
                    nn * l_ * sp
                    - (tc + l_ * cp) * aa
                    - e * a * cp
                    - dj * w2 * sp * cp
                    + tc * l_ * phid * phid * sp
                ) / (k2 + l_ * (l_ + tc * cp))
            else:  # feet down: held at the balance lean of a = 0
                phdd = -16.0 * (phr - steady_roll(0.0, c, g, l_, e, tc)) - 8.0 * phid
            phid += dt * phdd
            phi += dt * phid
        kap = kap_next
        ey += dt * u * math.sin(ep)
        ep += dt * (u * out_kap[i] - kr * sd)
        s += dt * sd
    state[0], state[1], state[2], state[3] = s, ey, ep, phi
    state[4], state[5], state[6] = phid, kap, x_cmd


def loop_constants(**k: float) -> np.ndarray:
    """The loop's constants in the order :func:`ride_block` unpacks them."""
    names = (
        "dt", "g", "l_", "k2", "e", "dj", "b_cg", "tc", "c1", "c2", "ky", "kv", "tp", "kmax",
        "tau_s", "v_feet",
    )  # fmt: skip
    return np.array([float(k[n]) for n in names], dtype=np.float64)


@numba.njit(cache=True, nogil=True)
def speed_limit_passes(v, ds, acc, brk, two):  # pragma: no cover - compiled
    """:func:`pipeline.sim.vehicle.speed_profile`'s two sequential passes over the arc-length
    grid, in place: forward v_i ≤ √(v_{i−1}² + 2 a ds), then backward for braking.

    ``two`` is 2.0, passed in rather than written: CPython's ``v ** 2`` is the C library's
    ``pow(v, 2.0)``, which is not always the correctly rounded v·v (it differs in about 0.08 %
    of speeds), and LLVM rewrites a literal ``pow(v, 2.0)`` into ``v * v``; a run-time exponent
    keeps the library's call, so the profile is the same doubles as the Python loop it
    replaced (``tests/test_sim_kernels.py``). ``min(v_i, s)`` of the Python keeps v_i unless
    s is smaller, as here.
    """
    n = v.size
    for i in range(1, n):
        s = math.sqrt(math.pow(v[i - 1], two) + 2.0 * acc * ds[i - 1])
        if s < v[i]:
            v[i] = s
    for i in range(n - 2, -1, -1):
        s = math.sqrt(math.pow(v[i + 1], two) + 2.0 * brk * ds[i])
        if s < v[i]:
            v[i] = s
