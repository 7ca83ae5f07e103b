"""The rotation stack of :func:`pipeline.frames.rot_nb`, compiled.

``rot_nb`` builds R_z(ψ), R_x(φ), R_y(θ) as (n, 3, 3) stacks and multiplies them, which costs
numpy about 0.8 µs a sample: ``np.matmul`` copies the strided stacks and calls BLAS once per
3 × 3 product. The simulator takes R_nb twice per 1 kHz truth sample (the IMU's lever arm and
the specific force in body axes), and the λ study simulates the campaign ~190 times, so this
was an eighth of a λ-case job.

The loop here gives the same doubles as that numpy expression on this project's machines.
Every element of a 3 × 3 product is the fused multiply-add chain that OpenBLAS's double
kernels compute on x86-64-v3 and later (and aarch64): ``fma(a2, b2, fma(a1, b1, fma(a0, b0,
+0)))``, one rounding per term, the accumulator starting at +0 (which decides the sign of a
zero element). ``tests/test_frames.py`` checks the kernel against that chain evaluated in exact
rational arithmetic, and against numpy to the last bit where numpy's BLAS fuses (it does on
every machine this project runs on; on a CPU without FMA numpy's differ by an ulp, the
kernel's do not).

Imported by :func:`pipeline.frames.rot_nb` for large stacks only, so a job that never rotates
a long signal never imports numba for it.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import types
from numba.core.extending import intrinsic

from pipeline.jit import numba


@intrinsic
def fma(typingctx, a, b, c):  # pragma: no cover - compiled
    """a·b + c with one rounding (LLVM's ``llvm.fma``: the FMA instruction, or libm's ``fma``
    where the CPU has none; never split into a multiply and an add)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@numba.njit(cache=True, nogil=True)
def _matmul3(a, b, out):  # pragma: no cover - compiled
    """out = a @ b for 3 × 3 ``a``, ``b``, each element as BLAS's fused chain (module doc)."""
    for i in range(3):
        for j in range(3):
            s = fma(a[i, 0], b[0, j], 0.0)
            s = fma(a[i, 1], b[1, j], s)
            out[i, j] = fma(a[i, 2], b[2, j], s)


@numba.njit(cache=True, nogil=True)
def rot_nb_rows(psi, phi, theta, cps, sps, cph, sph, cth, sth, out):  # pragma: no cover
    """out[k] = R_z(ψ_k) R_x(φ_k) R_y(θ_k), given the angles and their cosines and sines.

    The zeros and ones of the elementary rotations are ``0 * angle`` and ``1 + 0 * angle``, as
    in :func:`pipeline.frames.rot_nb` (a NaN angle makes its whole rotation NaN)."""
    a = np.empty((3, 3))
    b = np.empty((3, 3))
    m = np.empty((3, 3))
    r = np.empty((3, 3))
    for k in range(psi.size):
        zp, zh, zt = 0 * psi[k], 0 * phi[k], 0 * theta[k]
        a[0, 0], a[0, 1], a[0, 2] = cps[k], -sps[k], zp
        a[1, 0], a[1, 1], a[1, 2] = sps[k], cps[k], zp
        a[2, 0], a[2, 1], a[2, 2] = zp, zp, 1 + zp
        b[0, 0], b[0, 1], b[0, 2] = 1 + zh, zh, zh
        b[1, 0], b[1, 1], b[1, 2] = zh, cph[k], -sph[k]
        b[2, 0], b[2, 1], b[2, 2] = zh, sph[k], cph[k]
        _matmul3(a, b, m)
        b[0, 0], b[0, 1], b[0, 2] = cth[k], zt, sth[k]
        b[1, 0], b[1, 1], b[1, 2] = zt, 1 + zt, zt
        b[2, 0], b[2, 1], b[2, 2] = -sth[k], zt, cth[k]
        _matmul3(m, b, r)
        for i in range(3):
            for j in range(3):
                out[k, i, j] = r[i, j]
