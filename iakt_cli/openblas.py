"""OpenBLAS's settings, made when the package is imported and before NumPy or SciPy load their
OpenBLAS (``iakt``'s entry point imports the package first): how long idle workers spin, and how
many threads SciPy's and NumPy's libraries use. They change no number of this machine; the last
makes other machines give its numbers.

- ``OPENBLAS_THREAD_TIMEOUT`` (unless the user set it): OpenBLAS keeps its worker threads
  spinning for 2^28 CPU cycles (~0.1 s of CPU, measured) after every call it ran on them, before
  they sleep. A simulation here calls BLAS only on tiny matrices, but a few calls before and
  during it take the threaded path (a replay: the model check's rollout, P @ w); each left a
  worker spinning on a core the simulation and the log's writer thread need (~0.1 s of CPU in a
  0.35 s replay). 2^20 cycles (~0.3 ms) keep the workers awake between the back-to-back products
  of a DMP fit and let them sleep soon after. OpenBLAS reads the variable when it is loaded; a
  process that loaded NumPy before keeps its spinning.
- SciPy's OpenBLAS (``scipy.libs``: the LAPACK of ``scipy.linalg`` and of numba's
  ``np.linalg``) on one thread. Its matrices here are tiny, yet its ``getrs`` takes the threaded
  path even for ``expm``'s 3 x 3 (the DMP's step matrices, computed during a replay): the caller
  then waits for a worker to be woken and scheduled (milliseconds on a busy machine). One thread
  gives the same numbers (``getrs``'s threads split the right-hand sides, each solved alike).
- NumPy's OpenBLAS on :data:`NUMPY_BLAS_THREADS` threads whatever the machine: on one thread
  its large products (a DMP fit's ``P.T @ (xi F)``) round differently than on two or more (2, 4
  and 8 give the same bits), so a one-core machine, a process pinned to one core or
  ``OPENBLAS_NUM_THREADS=1`` learned other models than a 2-core machine from the same
  demonstrations (tests/test_blas.py). Two threads give every machine the same numbers (with
  the same OpenBLAS build and CPU kernels).
"""

from __future__ import annotations

import ctypes
import glob
import importlib.util
import os

NUMPY_BLAS_THREADS = 2


def library(package: str = "numpy", pattern: str = "libscipy_openblas64_*.so") -> str | None:
    """The first library ``pattern`` the wheel of ``package`` put beside it (``<package>.libs``),
    found without importing the package; None: none."""
    spec = importlib.util.find_spec(package)
    if spec is None or spec.origin is None:
        return None
    here = os.path.join(os.path.dirname(spec.origin), os.pardir, package + ".libs")
    found = sorted(glob.glob(os.path.join(here, pattern)))
    return found[0] if found else None


def set_threads(path: str | None, name: str, n: int) -> bool:
    """Call ``name(n)`` (an OpenBLAS's set-number-of-threads) of the library at ``path``, the
    library opened as the process has it or will (``RTLD_LOCAL``); False if it has none."""
    fn = None if path is None else getattr(ctypes.CDLL(path, mode=ctypes.RTLD_LOCAL), name, None)
    if fn is None:
        return False
    fn.argtypes = [ctypes.c_int]
    fn(n)
    return True


def numpy_threads() -> int | None:
    """NumPy's OpenBLAS's thread count now (None: not that library)."""
    path = library()
    fn = (
        None
        if path is None
        else getattr(ctypes.CDLL(path, mode=ctypes.RTLD_LOCAL), "scipy_openblas_get_num_threads64_", None)
    )
    return None if fn is None else int(fn())


def configure() -> None:
    """The three settings above (module docstring)."""
    os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "20")
    set_threads(library("scipy", "libscipy_openblas-*.so"), "scipy_openblas_set_num_threads", 1)
    set_threads(library(), "scipy_openblas_set_num_threads64_", NUMPY_BLAS_THREADS)
