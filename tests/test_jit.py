"""pipeline.jit: numba's BLAS probe without scipy.linalg's import, and nothing lost by it."""

import subprocess
import sys

import numpy as np

FRESH = r"""
import sys
import numpy as np
from pipeline.core.iir_kernel import sosfilt_rows

x = np.ones((1, 8))
sosfilt_rows(np.array([[1.0, 0.0, 0.0, 1.0, -0.5, 0.0]]), x, np.zeros((1, 1, 2)))
assert x[0, -1] == 2.0 - 2.0**-7, x  # y[n] = x[n] + y[n-1] / 2 from rest
import numba.np.arraymath as am
print("linalg_after_kernel", "scipy.linalg" in sys.modules, "blas", am._HAVE_BLAS)

import numba
@numba.njit
def dot(a, b):
    return np.dot(a, b)
a = np.arange(16.0).reshape(4, 4)
assert np.allclose(dot(a, a), a @ a)

import scipy.linalg
assert scipy.linalg.cython_blas is sys.modules["scipy.linalg.cython_blas"]
b = a + 10 * np.eye(4)
assert np.allclose(b @ scipy.linalg.solve(b, a[:, 0]), a[:, 0])
print("ok")
"""


def test_kernels_load_without_scipy_linalg_and_blas_still_works():
    out = subprocess.run(
        [sys.executable, "-c", FRESH], capture_output=True, text=True, check=True
    ).stdout.split()
    # A kernel ran without importing scipy.linalg, numba still found BLAS (its probe passed),
    # a kernel using np.dot compiled and ran, and scipy.linalg imported afterwards as usual.
    assert out == ["linalg_after_kernel", "False", "blas", "True", "ok"], out


def test_plain_import_where_numba_is_loaded_already():
    import numba.np.arraymath  # noqa: F401

    from pipeline import jit

    assert jit._import_without_scipy_linalg() is False
    assert np.isfinite(jit.numba.njit(lambda v: v * 2.0)(1.5))
