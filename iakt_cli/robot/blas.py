"""NumPy's own BLAS and LAPACK callable from compiled (numba) code.

NumPy's wheels carry their OpenBLAS (``numpy.libs/libscipy_openblas64_*.so``, 64-bit integers);
``A @ B.T`` and ``np.linalg.inv`` on small float64 matrices call its ``cblas_dgemm`` and
``dgesv``. The kernels here call the same two functions with the same arguments, so they give
NumPy's results bit for bit (tests/test_blas.py checks it on random matrices), which a compiled
kernel's own matrix product and inverse (numba's, through SciPy's LAPACK) do not.

:data:`AVAILABLE` is False where NumPy was built against another library (then the callers keep
NumPy's functions).
"""

from __future__ import annotations

import glob
import os
from typing import Any

import numba
import numpy as np
from numba import types
from numpy.typing import NDArray

from iakt_cli.compiled import link_local


def _library() -> str | None:
    here = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
    found = sorted(glob.glob(os.path.join(here, "libscipy_openblas64_*.so")))
    return found[0] if found else None


_LIB = _library()
AVAILABLE = _LIB is not None and link_local(
    _LIB, ("scipy_cblas_dgemm64_", "scipy_dgesv_64_", "scipy_cblas_ddot64_", "scipy_cblas_dgemv64_")
)

_p = types.voidptr
_i = types.int64
# void cblas_dgemm(order, transA, transB, M, N, K, alpha, A, lda, B, ldb, beta, C, ldc):
# the enums are C ints, the sizes 64-bit (ILP64)
_dgemm: Any = types.ExternalFunction(
    "scipy_cblas_dgemm64_",
    types.void(
        types.intc, types.intc, types.intc, _i, _i, _i, types.float64, _p, _i, _p, _i, types.float64, _p, _i
    ),
)
# void dgesv(n*, nrhs*, a*, lda*, ipiv*, b*, ldb*, info*) (Fortran: every argument a pointer)
_dgesv: Any = types.ExternalFunction("scipy_dgesv_64_", types.void(_p, _p, _p, _p, _p, _p, _p, _p))
# double cblas_ddot(n, x, incx, y, incy)
_ddot: Any = types.ExternalFunction("scipy_cblas_ddot64_", types.float64(_i, _p, _i, _p, _i))
# void cblas_dgemv(order, trans, M, N, alpha, A, lda, x, incx, beta, y, incy)
_dgemv: Any = types.ExternalFunction(
    "scipy_cblas_dgemv64_",
    types.void(types.intc, types.intc, _i, _i, types.float64, _p, _i, _p, _i, types.float64, _p, _i),
)
_ROW_MAJOR, _NO_TRANS, _TRANS = 101, 111, 112


@numba.njit(cache=True)
def rows_times(P: NDArray[np.float64], W: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover
    """``P[i] @ W`` ``(d,)`` for every row of C-contiguous ``P (n, k)``, ``W (k, d)``: ``(n, d)``,
    as NumPy computes a vector times a matrix (its ``dot`` for ``d = 1``, else ``gemv`` on
    ``W`` transposed)."""
    n, k = P.shape
    d = W.shape[1]
    out = np.empty((n, d))
    for i in range(n):
        if d == 1:
            out[i, 0] = _ddot(k, P[i].ctypes, 1, W.ctypes, 1)
        else:
            _dgemv(_ROW_MAJOR, _TRANS, k, d, 1.0, W.ctypes, d, P[i].ctypes, 1, 0.0, out[i].ctypes, 1)
    return out


@numba.njit(cache=True)
def dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:  # pragma: no cover
    """``a.dot(b)`` of two C-contiguous ``(n,)`` as NumPy computes it (``np.linalg.norm(a)`` is
    ``sqrt(dot(a, a))``)."""
    return _ddot(a.size, a.ctypes, 1, b.ctypes, 1)


@numba.njit(cache=True)
def gemm_nt(A: NDArray[np.float64], B: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover
    """``A @ B.T`` ``(m, p)`` for C-contiguous ``A (m, n)``, ``B (p, n)`` as NumPy computes it."""
    m, n = A.shape
    p = B.shape[0]
    out = np.empty((m, p))
    _dgemm(_ROW_MAJOR, _NO_TRANS, _TRANS, m, p, n, 1.0, A.ctypes, n, B.ctypes, n, 0.0, out.ctypes, p)
    return out


@numba.njit(cache=True)
def inv(A: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover
    """``np.linalg.inv(A)`` ``(n, n)``: LAPACK's ``dgesv`` on ``A`` in column order with the
    identity on the right, as NumPy calls it; ``LinAlgError`` for a singular ``A``, as NumPy."""
    n = A.shape[0]
    a = np.empty((n, n))
    b = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            a[j, i] = A[i, j]
        b[i, i] = 1.0
    nn = np.full(1, n, dtype=np.int64)
    piv = np.empty(n, dtype=np.int64)
    info = np.zeros(1, dtype=np.int64)
    _dgesv(nn.ctypes, nn.ctypes, a.ctypes, nn.ctypes, piv.ctypes, b.ctypes, nn.ctypes, info.ctypes)
    if info[0] > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    return b.T.copy()
