"""The engine harmonics of :class:`pipeline.sim.vibration.VibrationStream`, compiled.

Four harmonics on six channels is 24 sines per 4 kHz sample; in numpy each harmonic also made
five (m, 6) temporaries, and the block was half of a simulated run's time (the λ study simulates
the campaign ~190 times). The loop does the numpy expression's operations in its order, so the
values are the same doubles (``tests/test_sim_kernels.py`` checks against the numpy form; numpy
without AVX-512 and numba both call the C library's ``sin``).

Imported by :meth:`VibrationStream.block` only, so a job that does not simulate never imports
numba for it.
"""

from __future__ import annotations

import math

from pipeline.jit import numba


@numba.njit(cache=True, nogil=True)
def add_engine_harmonics(
    out, phase, f_fire, amp, orders, rels, amp6, ph0, f_max
):  # pragma: no cover - compiled
    """``out[i, c] += Σ_j [order_j f_fire < f_max] · amp · rel_j · amp6[c] · sin(order_j φ + ph0[j, c])``,
    harmonic by harmonic (numpy's ``(ok * amp * rel)[:, None] * amp6 * np.sin(order * phase[:,
    None] + ph0[j])`` added to ``out`` for each j in turn)."""
    m = phase.size
    for j in range(orders.size):
        order = orders[j]
        rel = rels[j]
        for i in range(m):
            ok = 1.0 if order * f_fire[i] < f_max else 0.0
            w = ok * amp[i] * rel
            x = order * phase[i]
            for c in range(6):
                out[i, c] += w * amp6[c] * math.sin(x + ph0[j, c])


@numba.njit(cache=True, nogil=True)
def add_road_noise(out, w, k6, s):  # pragma: no cover - compiled
    """``out[i, c] += (w[i, c] · k6[c]) · s[i]``: numpy's ``out += w * k6 * s[:, None]`` in one
    pass instead of two (m, 6) temporaries (the filtered road noise, its per-channel scale and
    its speed factor)."""
    for i in range(w.shape[0]):
        for c in range(6):
            out[i, c] += (w[i, c] * k6[c]) * s[i]
