"""Butterworth filters as second-order sections, and low-order recursive filters, without
``scipy.signal``.

The estimator filters with a Butterworth low-pass run forward and backward (thesis Figs. 9,
10: the conditioning's low-pass, and the fused roll's complementary split). ``scipy.signal``
does this well, but importing it costs a job 0.5-0.8 s (it imports ``scipy.stats``,
``scipy.optimize`` and ``scipy.interpolate`` with it): more than the work of most jobs, and a
campaign runs dozens of them (issue #28, per-job start-up). This module does the two steps the
estimator needs, the design (:func:`butter_lowpass_sos`, ``scipy.signal.butter(N, f,
output="sos", fs=fs)``) and the forward-backward pass (:func:`sosfiltfilt`,
``scipy.signal.sosfiltfilt`` with odd padding), in the same floating-point operations in the
same order as scipy 1.11-1.17 (BSD-3-Clause) does, so the results are the same doubles
(``tests/test_iir.py`` compares them bit for bit).

The simulator's filters are here for the same reason (a ``simulate`` job and every λ-study case
job imported ``scipy.signal`` for them, 0.7-1.3 s): the band-pass design of its road noise
(:func:`butter_bandpass_sos`, ``lp2bp_zpk`` then the same steps), the forward pass with states
carried from block to block (:func:`sosfilt`), the bilinear transform of its suspension and lag
models (:func:`bilinear`, scipy's numpy polynomial arithmetic) and their direct-form II
transposed recursion (:func:`lfilter`), again the same doubles as scipy's.

The design follows scipy's path: the analog prototype's poles (``buttap``), the pre-warped
cut-off (bilinear transform, ω = 2 fs tan(π f / fs)), ``lp2lp_zpk``, ``bilinear_zpk``, then
``zpk2sos``'s pairing of the poles closest to the unit circle last, each section's
coefficients from the expanded polynomials, the gain in the first.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

# scipy.signal._filter_design._cplxreal's tolerance for a real root.
_TOL = 100 * np.finfo(np.float64).eps


def _poly(roots: NDArray) -> NDArray:
    """The monic polynomial with ``roots`` (``np.poly``), real when they are conjugate pairs."""
    roots = np.atleast_1d(np.asarray(roots))
    if roots.shape[0] == 0:
        return np.asarray(1.0)
    a = np.ones((1,), dtype=roots.dtype)
    one = np.ones_like(roots[0])
    for r in roots:
        a = np.convolve(a, np.stack((one, -r)), mode="full")
    if np.iscomplexobj(a):
        r = np.asarray(roots, dtype=np.complex128)
        if np.all(np.sort(r.imag) == np.sort(np.conj(r).imag)):
            a = np.asarray(a.real, copy=True)
    return a


def _section(z: list, p: list) -> NDArray:
    """One second-order section [b0 b1 b2 1 a1 a2] with zeros ``z``, poles ``p``, gain 1."""
    sos = np.zeros(6)
    b = np.atleast_1d(_poly(np.asarray(z)))  # scipy's 1.0 · poly(z): the same doubles
    a = np.atleast_1d(_poly(np.asarray(p)))
    sos[3 - len(b) : 3] = b
    sos[6 - len(a) : 6] = a
    return sos


def _conjugate_halves(z: NDArray) -> NDArray:
    """The complex roots of ``z`` once each (positive imaginary part) followed by the real ones,
    both sorted (scipy's ``_cplxreal``; every root here has its conjugate)."""
    z = np.atleast_1d(z)
    if z.size == 0:
        return z
    z = z[np.lexsort((abs(z.imag), z.real))]
    real = abs(z.imag) <= _TOL * abs(z)
    zr = z[real].real
    if len(zr) == len(z):
        return zr
    z = z[~real]
    zp = z[z.imag > 0]
    zn = z[z.imag < 0]
    same_real = np.diff(zp.real) <= _TOL * abs(zp[:-1])
    diffs = np.diff(np.concatenate(([0], same_real, [0])))
    for start, stop in zip(np.nonzero(diffs > 0)[0], np.nonzero(diffs < 0)[0] + 1, strict=True):
        for chunk in (zp[start:stop], zn[start:stop]):
            chunk[...] = chunk[np.lexsort([abs(chunk.imag)])]
    return np.concatenate(((zp + zn.conj()) / 2, zr))


def _nearest(fro: NDArray, to: complex, which: str) -> int:
    order = np.argsort(np.abs(fro - to))
    if which == "any":
        return int(order[0])
    mask = np.isreal(fro[order])
    if which == "complex":
        mask = ~mask
    return int(order[np.nonzero(mask)[0][0]])


def _worst(p: NDArray) -> int:
    # digital: the pole closest to the unit circle
    return int(np.argmin(np.abs(1 - np.abs(p))))


def _zpk2sos(z: NDArray, p: NDArray, k: float) -> NDArray:
    """scipy's ``zpk2sos(z, p, k)`` for a digital filter (pairing "nearest")."""
    p = np.concatenate((p, np.zeros(max(len(z) - len(p), 0))))
    z = np.concatenate((z, np.zeros(max(len(p) - len(z), 0))))
    n_sections = (max(len(p), len(z)) + 1) // 2
    if len(p) % 2 == 1:
        p = np.concatenate((p, [0.0]))
        z = np.concatenate((z, [0.0]))
    z = _conjugate_halves(z)
    p = _conjugate_halves(p)
    sos = np.zeros((n_sections, 6))
    for si in range(n_sections - 1, -1, -1):  # the worst poles last
        i1 = _worst(p)
        p1 = p[i1]
        p = np.delete(p, i1)
        if np.isreal(p1) and np.isreal(p).sum() == 0:  # the last real pole
            j = _nearest(z, p1, "real")
            z1 = z[j]
            z = np.delete(z, j)
            sos[si] = _section([z1, 0], [p1, 0])
        elif (
            len(p) + 1 == len(z)
            and not np.isreal(p1)
            and np.isreal(p).sum() == 1
            and np.isreal(z).sum() == 1
        ):  # one real pole and one real zero left: a complex zero for this pair
            j = _nearest(z, p1, "complex")
            z1 = z[j]
            z = np.delete(z, j)
            sos[si] = _section([z1, z1.conj()], [p1, p1.conj()])
        else:
            if np.isreal(p1):
                real = np.flatnonzero(np.isreal(p))
                i2 = real[_worst(p[real])]
                p2 = p[i2]
                p = np.delete(p, i2)
            else:
                p2 = p1.conj()
            if len(z) > 0:
                j = _nearest(z, p1, "any")
                z1 = z[j]
                z = np.delete(z, j)
                if not np.isreal(z1):
                    sos[si] = _section([z1, z1.conj()], [p1, p2])
                elif len(z) > 0:
                    j = _nearest(z, p1, "real")
                    z2 = z[j]
                    z = np.delete(z, j)
                    sos[si] = _section([z1, z2], [p1, p2])
                else:
                    sos[si] = _section([z1], [p1, p2])
            else:
                sos[si] = _section([], [p1, p2])
    sos[0][:3] *= k
    return sos


def _butter_prototype(order: int) -> tuple[NDArray, NDArray, int]:
    """``buttap``: no zeros and ``order`` poles on the unit circle's left half; and the order."""
    if int(order) != order or order < 1:
        raise ValueError(f"order={order} must be an integer >= 1")
    n = int(order)
    m = np.arange(-n + 1, n, 2, dtype=np.float64)
    return np.asarray([], dtype=np.float64), -np.exp(1j * np.pi * m / (2 * n)), n


def _bilinear_sos(z: NDArray, p: NDArray, k: float) -> NDArray[np.float64]:
    """``bilinear_zpk`` at scipy's normalised fs = 2 (the zeros at infinity go to z = -1),
    then ``zpk2sos``."""
    degree = p.shape[0] - z.shape[0]
    fs2 = 2.0 * 2.0
    z_z = (fs2 + z) / (fs2 - z)
    p_z = (fs2 + p) / (fs2 - p)
    z_z = np.concatenate((z_z, -np.ones(degree)))
    k_z = k * np.real(np.prod(fs2 - z) / np.prod(fs2 - p))
    return _zpk2sos(z_z, p_z, float(k_z))


def butter_bandpass_sos(order: int, band_hz: tuple[float, float], fs_hz: float) -> NDArray:
    """Digital Butterworth band-pass of ``order`` between ``band_hz`` = (low, high) for sample
    rate ``fs_hz``, as (order, 6) second-order sections (the same doubles as
    ``scipy.signal.butter(order, band_hz, btype="bandpass", output="sos", fs=fs_hz)``)."""
    z, p, _ = _butter_prototype(order)
    wn = np.asarray(band_hz, dtype=np.float64) / (fs_hz / 2)
    if wn.shape != (2,) or not (0 < wn[0] < wn[1] < 1):
        raise ValueError(f"band_hz={band_hz} must be (low, high) in (0, fs/2 = {fs_hz / 2})")
    warped = 2 * 2.0 * np.tan(np.pi * wn / 2.0)  # pre-warped at scipy's normalised fs = 2
    bw = float(warped[1] - warped[0])
    wo = float(np.sqrt(warped[0] * warped[1]))
    # lp2bp_zpk: scale to the bandwidth, then shift each root to ±wo (complex square roots)
    degree = p.shape[0] - z.shape[0]
    z_lp = (z * bw / 2).astype(np.complex128)
    p_lp = (p * bw / 2).astype(np.complex128)
    z_bp = np.concatenate((z_lp + np.sqrt(z_lp**2 - wo**2), z_lp - np.sqrt(z_lp**2 - wo**2)))
    p_bp = np.concatenate((p_lp + np.sqrt(p_lp**2 - wo**2), p_lp - np.sqrt(p_lp**2 - wo**2)))
    z_bp = np.concatenate((z_bp, np.zeros(degree)))  # the degree zeros at the origin
    return _bilinear_sos(z_bp, p_bp, 1.0 * bw**degree)


def butter_lowpass_sos(order: int, cutoff_hz: float, fs_hz: float) -> NDArray[np.float64]:
    """Digital Butterworth low-pass of ``order`` at ``cutoff_hz`` for sample rate ``fs_hz``, as
    (⌈order/2⌉, 6) second-order sections [b0 b1 b2 1 a1 a2] (the same doubles as
    ``scipy.signal.butter(order, cutoff_hz, output="sos", fs=fs_hz)``)."""
    z, p, _ = _butter_prototype(order)
    wn = np.asarray(cutoff_hz, dtype=np.float64) / (fs_hz / 2)
    if not 0 < wn < 1:
        raise ValueError(f"cutoff_hz={cutoff_hz} must lie in (0, fs/2 = {fs_hz / 2})")
    # Pre-warp (scipy designs on the normalised frequency, fs = 2), then lp2lp_zpk.
    wo = float(2 * 2.0 * np.tan(np.pi * wn / 2.0))
    degree = p.shape[0] - z.shape[0]
    return _bilinear_sos(wo * z, wo * p, 1.0 * wo**degree)


def _checked_sos(sos: NDArray) -> NDArray[np.float64]:
    sos = np.atleast_2d(np.asarray(sos, dtype=np.float64))
    if sos.ndim != 2 or sos.shape[1] != 6 or not np.all(sos[:, 3] == 1):
        raise ValueError("sos must be (n_sections, 6) with sos[:, 3] == 1")
    return sos


def sosfilt_zi(sos: NDArray) -> NDArray[np.float64]:
    """Initial state of each section for a step response at steady state, per unit input
    (``scipy.signal.sosfilt_zi``: each section's ``lfilter_zi`` times the DC gain before it)."""
    sos = np.asarray(sos, dtype=np.float64)
    zi = np.empty((sos.shape[0], 2))
    scale = 1.0
    for s in range(sos.shape[0]):
        b, a = sos[s, :3], sos[s, 3:]
        if a[0] != 1.0:
            b, a = b / a[0], a / a[0]
        # lfilter_zi: solve (I - Aᵀ) zi = b[1:] - a[1:] b[0], A the companion matrix of a.
        companion = np.zeros((2, 2))
        companion[0] = -a[1:] / (1.0 * a[0])
        companion[1, 0] = 1
        zi[s] = scale * np.linalg.solve(np.eye(2) - companion.T, b[1:] - a[1:] * b[0])
        scale *= np.sum(sos[s, :3]) / np.sum(sos[s, 3:])
    return zi


def sosfiltfilt(sos: NDArray, x: NDArray, axis: int = -1, padlen: int | None = None) -> NDArray:
    """Forward-backward (zero-phase) filtering along ``axis`` with odd padding of ``padlen``
    samples (default 3 × the taps), each pass started at steady state on its first sample."""
    from pipeline.core.iir_kernel import sosfilt_rows

    sos = _checked_sos(sos)
    x = np.asarray(x, dtype=np.float64)
    n_sections = sos.shape[0]
    ntaps = 2 * n_sections + 1
    ntaps -= min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum())
    edge = ntaps * 3 if padlen is None else int(padlen)
    if x.shape[axis] <= edge:
        raise ValueError(f"the input's {x.shape[axis]} samples must be more than padlen={edge}")
    rows = np.moveaxis(x, axis, -1)
    shape = rows.shape
    rows = rows.reshape(-1, shape[-1])
    if edge > 0:  # odd extension: 2 x[0] - x[n:0:-1], x, 2 x[-1] - x[-2:-(n+2):-1]
        rows = np.concatenate(
            (
                2 * rows[:, :1] - rows[:, edge:0:-1],
                rows,
                2 * rows[:, -1:] - rows[:, -2 : -(edge + 2) : -1],
            ),
            axis=1,
        )
    zi = sosfilt_zi(sos)
    y = np.array(rows, order="C")
    state = np.ascontiguousarray(zi[None, :, :] * y[:, :1, None])
    sosfilt_rows(sos, y, state)
    y = np.array(y[:, ::-1], order="C")
    state = np.ascontiguousarray(zi[None, :, :] * y[:, :1, None])
    sosfilt_rows(sos, y, state)
    y = y[:, ::-1]
    if edge > 0:
        y = y[:, edge:-edge]
    return np.moveaxis(y.reshape((*shape[:-1], y.shape[-1])), -1, axis)


def sosfilt(
    sos: NDArray, x: NDArray, axis: int = -1, zi: NDArray | None = None
) -> NDArray | tuple[NDArray, NDArray]:
    """``x`` filtered along ``axis`` through the sections ``sos``, from the states ``zi``
    (scipy's shape: (n_sections,) + the shape of ``x`` with ``x.shape[axis]`` replaced by 2;
    none: from rest): ``y``, or ``(y, zf)`` with the final states, of ``zi``'s shape, when ``zi``
    is given (``scipy.signal.sosfilt``, the same doubles)."""
    from pipeline.core.iir_kernel import sosfilt_rows

    sos = _checked_sos(sos)
    x = np.asarray(x, dtype=np.float64)
    axis = axis % x.ndim
    ns = sos.shape[0]
    if zi is not None:
        zi = np.asarray(zi, dtype=np.float64)
        want = (ns, *x.shape[:axis], 2, *x.shape[axis + 1 :])
        if zi.shape != want:
            raise ValueError(f"zi has shape {zi.shape}, not {want}")
    if x.ndim == 2 and axis == 0:  # (samples, signals): filtered side by side, no transpose
        return _sosfilt_columns(sos, x, zi)
    rows = np.moveaxis(x, axis, -1)
    shape = rows.shape
    y = np.array(rows.reshape(-1, shape[-1]), order="C")
    if zi is None:
        state = np.zeros((y.shape[0], ns, 2))
    else:
        # (signals, sections, 2), a copy: the kernel writes the states in place
        zs = np.moveaxis(zi, axis + 1, -1)
        state = np.array(np.moveaxis(zs.reshape(ns, -1, 2), 1, 0), order="C")
    sosfilt_rows(sos, y, state)
    y = np.moveaxis(y.reshape(shape), -1, axis)
    if zi is None:
        return y
    zf = np.moveaxis(np.moveaxis(state, 0, 1).reshape(zs.shape), -1, axis + 1)
    return y, zf


def _sosfilt_columns(
    sos: NDArray, x: NDArray, zi: NDArray | None
) -> NDArray | tuple[NDArray, NDArray]:
    """:func:`sosfilt` of a 2-D ``x`` along axis 0 (``zi`` checked: (n_sections, 2, signals))."""
    from pipeline.core.iir_kernel import sosfilt_columns

    y = np.array(x, order="C")
    if zi is None:
        sosfilt_columns(sos, y, np.zeros((sos.shape[0], 2, x.shape[1])))
        return y
    state = np.array(zi, order="C")  # a copy: the kernel writes it
    sosfilt_columns(sos, y, state)
    return y, state


def bilinear(b: NDArray, a: NDArray, fs: float) -> tuple[NDArray, NDArray]:
    """The digital (b, a) of the analog transfer function b(s)/a(s) by the bilinear transform
    at sample rate ``fs`` (``scipy.signal.bilinear``: the same numpy polynomial arithmetic, so
    the same doubles)."""
    b = np.trim_zeros(np.atleast_1d(np.asarray(b, dtype=np.float64)), "f")
    a = np.trim_zeros(np.atleast_1d(np.asarray(a, dtype=np.float64)), "f")
    if a.size == 0:
        raise ValueError("bilinear: the denominator is zero")
    fac = np.sqrt(fs * 2)
    zp1 = np.polynomial.Polynomial((+1, 1)) / fac  # (z + 1) / fac
    zm1 = np.polynomial.Polynomial((-1, 1)) * fac  # (z - 1) · fac
    n = max(len(a), len(b)) - 1
    num = sum(b_ * zp1 ** (n - q) * zm1**q for q, b_ in enumerate(b[::-1]))
    den = sum(a_ * zp1 ** (n - q) * zm1**q for q, a_ in enumerate(a[::-1]))
    # scipy's normalize: the denominator's leading zeros trimmed, both over its first term, the
    # numerator's leading (near-)zero terms trimmed, one kept
    num = np.atleast_2d(num.coef[::-1].copy())
    den = np.trim_zeros(den.coef[::-1].copy(), "f")
    num, den = num / den[0], den / den[0]
    lead = 0
    for j in range(num.shape[-1]):
        if np.all(np.abs(num[:, j]) <= 1e-14):
            lead += 1
        else:
            break
    if lead:
        num = num[:, min(lead, num.shape[1] - 1) :]
    return num[0, :], den


def lfilter(b: NDArray, a: NDArray, x: NDArray, axis: int = -1) -> NDArray[np.float64]:
    """``x`` through b/a along ``axis``, from rest (``scipy.signal.lfilter(b, a, x, axis)`` for
    a recursive filter, ``len(a)`` ≥ 2: the same doubles)."""
    from pipeline.core.iir_kernel import lfilter_row

    b = np.atleast_1d(np.asarray(b, dtype=np.float64))
    a = np.atleast_1d(np.asarray(a, dtype=np.float64))
    x = np.asarray(x, dtype=np.float64)
    if a.ndim != 1 or b.ndim != 1 or a.size < 2 or a[0] == 0:
        raise ValueError("lfilter: a must be 1-D, with a[0] != 0 and at least two terms")
    n = max(a.size, b.size)  # both padded to one length, then over a[0], as scipy's kernel
    bb = np.zeros(n)
    aa = np.zeros(n)
    bb[: b.size] = b
    aa[: a.size] = a
    a0 = aa[0]
    bb /= a0
    aa /= a0
    rows = np.moveaxis(x, axis, -1)
    shape = rows.shape
    rows = np.ascontiguousarray(rows.reshape(-1, shape[-1]))
    y = np.empty_like(rows)
    for i in range(rows.shape[0]):
        lfilter_row(bb, aa, rows[i], y[i])
    return np.moveaxis(y.reshape(shape), -1, axis)
