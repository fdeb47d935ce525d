"""NumPy's own BLAS and LAPACK callable from compiled (numba) code.

NumPy's wheels carry their OpenBLAS (``numpy.libs/libscipy_openblas64_*.so``, 64-bit integers);
``A @ B``, ``A @ B.T``, ``np.linalg.inv`` and ``np.linalg.eigvalsh`` on small float64 matrices
call its ``cblas_dgemm``, ``dgesv`` and ``dsyevd``. The kernels here call the same functions with
the same arguments, so they give NumPy's results bit for bit (tests/test_blas.py checks it on
random matrices), which a compiled kernel's own matrix product, inverse and eigenvalues
(numba's, through SciPy's LAPACK) do not. Likewise :func:`exp` calls NumPy's own float64 ``exp``
loop (the function ``np.exp`` runs on a float64 array, from the ufunc's public C struct): numba's
``np.exp`` is the C library's, which differs from NumPy's in the last bit for ~5 % of arguments.

:data:`AVAILABLE` is False where NumPy was built against another library or its ``exp`` loop is
not found (then the callers keep NumPy's functions).
"""

from __future__ import annotations

import ctypes
from typing import Any

import llvmlite.binding as llvm
import numba
import numpy as np
from numba import types
from numpy.typing import NDArray

from iakt_cli.compiled import link_local
from iakt_cli.openblas import library as _library


class _UFunc(ctypes.Structure):
    """The head of NumPy's ``PyUFuncObject`` (numpy/ufuncobject.h), up to its loops' types."""

    _fields_ = [
        ("ob_refcnt", ctypes.c_ssize_t),
        ("ob_type", ctypes.c_void_p),
        ("nin", ctypes.c_int),
        ("nout", ctypes.c_int),
        ("nargs", ctypes.c_int),
        ("identity", ctypes.c_int),
        ("functions", ctypes.POINTER(ctypes.c_void_p)),
        ("data", ctypes.POINTER(ctypes.c_void_p)),
        ("ntypes", ctypes.c_int),
        ("reserved1", ctypes.c_int),
        ("name", ctypes.c_char_p),
        ("types", ctypes.POINTER(ctypes.c_char)),
    ]


def _float64_loop(ufunc: np.ufunc, symbol: str) -> bool:
    """Make the float64 -> float64 inner loop of the one-input ``ufunc`` callable from compiled
    code as ``symbol`` (``void loop(char **args, npy_intp *n, npy_intp *steps, void *data)``,
    its data NULL); False if the ufunc has no such loop or its struct is not the one expected."""
    u = _UFunc.from_address(id(ufunc))
    if u.nin != 1 or u.nargs != 2 or u.name != ufunc.__name__.encode():
        return False
    d = np.dtype(np.float64).num
    for i in range(u.ntypes):
        if ord(u.types[2 * i]) == d and ord(u.types[2 * i + 1]) == d:
            if u.data[i] is not None:
                return False
            llvm.add_symbol(symbol, u.functions[i])
            return True
    return False


_LIB = _library()
AVAILABLE = (
    _LIB is not None
    and link_local(
        _LIB,
        ("scipy_cblas_dgemm64_", "scipy_dgesv_64_", "scipy_cblas_ddot64_", "scipy_cblas_dgemv64_",
         "scipy_dsyevd_64_"),
    )  # fmt: skip
    and _float64_loop(np.exp, "iakt_numpy_exp_float64")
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
# void dsyevd(jobz*, uplo*, n*, a*, lda*, w*, work*, lwork*, iwork*, liwork*, info*) (as NumPy
# calls it: no hidden lengths of the two characters)
_dsyevd: Any = types.ExternalFunction("scipy_dsyevd_64_", types.void(*([_p] * 11)))
# NumPy's float64 exp loop (_float64_loop)
_exp_loop: Any = types.ExternalFunction("iakt_numpy_exp_float64", types.void(_p, _p, _p, _p))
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
def matvec(A: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover
    """``A @ v`` ``(m,)`` for C-contiguous ``A (m, n)``, ``v (n,)`` as NumPy computes it (its
    ``gemv``; its ``dot`` for one row)."""
    m, n = A.shape
    out = np.empty(m)
    if m == 1:
        out[0] = _ddot(n, A.ctypes, 1, v.ctypes, 1)
    else:
        _dgemv(_ROW_MAJOR, _NO_TRANS, m, n, 1.0, A.ctypes, n, v.ctypes, 1, 0.0, out.ctypes, 1)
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
def gemm_nn(A: NDArray[np.float64], B: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover
    """``A @ B`` ``(m, p)`` for C-contiguous ``A (m, n)``, ``B (n, p)`` as NumPy computes it for
    ``m, p > 1`` (a vector's product NumPy takes to ``gemv``)."""
    m, n = A.shape
    p = B.shape[1]
    out = np.empty((m, p))
    _dgemm(_ROW_MAJOR, _NO_TRANS, _NO_TRANS, m, p, n, 1.0, A.ctypes, n, B.ctypes, p, 0.0, out.ctypes, p)
    return out


@numba.njit(cache=True)
def eigvalsh(A: NDArray[np.float64]) -> NDArray[np.float64]:  # pragma: no cover
    """``np.linalg.eigvalsh(A)`` ``(n,)`` of ``A (n, n)`` (its lower triangle), ascending: LAPACK's
    ``dsyevd`` (``jobz = 'N'``, ``uplo = 'L'``) on ``A`` in column order, with the workspace
    its query names, as NumPy calls it; ``LinAlgError`` where it does not converge, as NumPy."""
    n = A.shape[0]
    a = np.empty(n * n)
    for i in range(n):
        for j in range(n):
            a[i + j * n] = A[i, j]
    c = np.array([ord("N"), ord("L")], dtype=np.uint8)
    nn = np.full(1, n, dtype=np.int64)
    lda = np.full(1, max(n, 1), dtype=np.int64)
    w = np.empty(n)
    q_work = np.empty(1)
    q_iwork = np.empty(1, dtype=np.int64)
    lw = np.full(1, -1, dtype=np.int64)
    liw = np.full(1, -1, dtype=np.int64)
    info = np.zeros(1, dtype=np.int64)
    # the workspace query, then the call
    _dsyevd(c[0:].ctypes, c[1:].ctypes, nn.ctypes, a.ctypes, lda.ctypes, w.ctypes, q_work.ctypes,
            lw.ctypes, q_iwork.ctypes, liw.ctypes, info.ctypes)  # fmt: skip
    if info[0] != 0:
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    lw[0] = np.int64(q_work[0])
    liw[0] = q_iwork[0]
    work = np.empty(lw[0])
    iwork = np.empty(liw[0], dtype=np.int64)
    _dsyevd(c[0:].ctypes, c[1:].ctypes, nn.ctypes, a.ctypes, lda.ctypes, w.ctypes, work.ctypes,
            lw.ctypes, iwork.ctypes, liw.ctypes, info.ctypes)  # fmt: skip
    if info[0] != 0:
        raise np.linalg.LinAlgError("Eigenvalues did not converge")
    return w


@numba.njit(cache=True)
def exp(x: float) -> float:  # pragma: no cover
    """``np.exp(x)`` of a float64 ``x``: NumPy's own loop on the one element."""
    buf = np.empty(2)
    buf[0] = x
    args = np.empty(2, dtype=np.int64)
    args[0] = buf.ctypes.data
    args[1] = buf.ctypes.data + 8
    n = np.ones(1, dtype=np.int64)
    steps = np.full(2, 8, dtype=np.int64)
    _exp_loop(args.ctypes, n.ctypes, steps.ctypes, 0)
    return buf[1]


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
