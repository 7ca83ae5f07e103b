"""numba, imported for this project's kernels without importing ``scipy.linalg``.

Every compiled kernel's module imports numba from here (``from pipeline.jit import numba``).

Why: when numba's CPU target loads its array functions (``numba.np.arraymath``, at the first
call of any kernel, a cached one too) it probes for BLAS with ``import
scipy.linalg.cython_blas``. That import runs the ``scipy.linalg`` package's ``__init__``, about
0.2 s of every job that calls a kernel (issue #28's start-up), for ``np.dot`` in compiled code,
which none of our kernels uses.

What: the probe's extension module is loaded from its file without the package's
``__init__``, numba's array functions are imported while it is there (so the probe passes, as
it would have), and the ``sys.modules`` entry is removed again. A later ``import scipy.linalg``
then runs as usual and binds the same module object (Cython returns the module it made), and a
kernel that does use ``np.dot`` still compiles (numba imports the module again when it needs the
functions). ``tests/test_jit.py`` checks all three in a fresh interpreter. Where anything is not
as expected (another scipy layout, numba already loaded), numba is imported the plain way.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

_PROBE = "scipy.linalg.cython_blas"


def _import_without_scipy_linalg() -> bool:
    """numba and its array functions imported with the BLAS probe's module loaded directly;
    False (nothing changed) where that does not apply."""
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return False
    try:
        scipy_spec = importlib.util.find_spec("scipy")
        if scipy_spec is None or not scipy_spec.submodule_search_locations:
            return False
        linalg = Path(next(iter(scipy_spec.submodule_search_locations))) / "linalg"
        files = sorted(linalg.glob("cython_blas.*.so")) + sorted(linalg.glob("cython_blas.*.pyd"))
        if len(files) != 1:
            return False
        spec = importlib.util.spec_from_file_location(_PROBE, files[0])
        if spec is None or spec.loader is None:
            return False
        module = importlib.util.module_from_spec(spec)
        sys.modules[_PROBE] = module
        try:
            spec.loader.exec_module(module)
            import numba.np.arraymath  # noqa: F401  (the probe runs now, and passes)
        finally:
            sys.modules.pop(_PROBE, None)
    except Exception:  # only a start-up saving: fall back to the plain import
        return False
    return True


_import_without_scipy_linalg()

import numba  # noqa: E402  (after the probe's module, by design)

__all__ = ["numba"]
