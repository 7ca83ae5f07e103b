"""The second-order-section recursion of :func:`pipeline.core.iir.sosfiltfilt`, compiled.

A recursive filter cannot be vectorised over samples. The loop is scipy's ``_sosfilt`` kernel
(direct form II transposed, section after section per sample) in its order of operations, so
it gives the same doubles (``tests/test_iir.py``). Imported when a filter runs, so a job that
does not filter never imports numba for it.
"""

from __future__ import annotations

import numpy as np

from pipeline.jit import numba


@numba.njit(cache=True, nogil=True)
def sosfilt_rows(sos, x, zi):  # pragma: no cover - compiled
    """Filter each row of ``x`` (signals, samples) in place through the sections ``sos``
    (n, 6), from and into the states ``zi`` (signals, n, 2)."""
    for i in range(x.shape[0]):
        for n in range(x.shape[1]):
            x_cur = x[i, n]
            for s in range(sos.shape[0]):
                x_new = sos[s, 0] * x_cur + zi[i, s, 0]
                zi[i, s, 0] = sos[s, 1] * x_cur - sos[s, 4] * x_new + zi[i, s, 1]
                zi[i, s, 1] = sos[s, 2] * x_cur - sos[s, 5] * x_new
                x_cur = x_new
            x[i, n] = x_cur


@numba.njit(cache=True, nogil=True)
def sosfilt_columns(sos, x, zi):  # pragma: no cover - compiled
    """Filter each column of ``x`` (samples, signals) in place through the sections ``sos``
    (n, 6), from and into the states ``zi`` (n, 2, signals): :func:`sosfilt_rows`' operations
    on each signal, the signals side by side. Their recursions are independent, so the CPU
    overlaps them where one row's recursion waits on its previous sample (the simulator's
    (m, 6) vibration at 4 kHz: about 3× faster), and the (m, 6) input needs no transpose."""
    for n in range(x.shape[0]):
        for s in range(sos.shape[0]):
            b0, b1, b2, a1, a2 = sos[s, 0], sos[s, 1], sos[s, 2], sos[s, 4], sos[s, 5]
            for c in range(x.shape[1]):
                x_cur = x[n, c]
                x_new = b0 * x_cur + zi[s, 0, c]
                zi[s, 0, c] = b1 * x_cur - a1 * x_new + zi[s, 1, c]
                zi[s, 1, c] = b2 * x_cur - a2 * x_new
                x[n, c] = x_new


@numba.njit(cache=True, nogil=True)
def lfilter_row(b, a, x, y):  # pragma: no cover - compiled
    """``y`` = ``x`` through the transfer function b/a from rest (``b``, ``a`` of one length,
    ``a[0]`` = 1): scipy's ``lfilter`` kernel (direct form II transposed) in its order of
    operations."""
    n = b.shape[0]
    z = np.zeros(max(n - 1, 1))
    for k in range(x.shape[0]):
        xn = x[k]
        if n > 1:
            yn = z[0] + b[0] * xn
            for m in range(n - 2):
                z[m] = z[m + 1] + xn * b[m + 1] - yn * a[m + 1]
            z[n - 2] = xn * b[n - 1] - yn * a[n - 1]
        else:
            yn = xn * b[0]
        y[k] = yn
