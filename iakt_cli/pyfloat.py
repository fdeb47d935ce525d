"""Python's and NumPy's float operations, bit for bit, inside compiled (numba) code.

Moving a computation from Python into a compiled kernel must not change a single bit of a log:
a few operations round differently when LLVM compiles them than when Python or NumPy run them.

- :func:`cpow`: ``x ** y`` on floats is C's ``pow`` in Python and NumPy; LLVM turns
  ``x ** 2.0`` into ``x * x``, which differs from glibc's ``pow`` (0.52 ulp at worst) in about
  one case in a thousand. This calls the C library's ``pow`` under its ``_Float64`` name
  ``powf64``, which LLVM does not rewrite (glibc; elsewhere ``pow``).
- :func:`dot2`: NumPy's dot of two 2-vectors (OpenBLAS's kernel) is ``fma(a1, b1, a0 b0)``.
- :func:`np_sum`: NumPy's ``a.sum()`` of a contiguous float64 vector: pairwise, eight lanes
  over blocks of up to 128 (a compiled loop adds in order, which rounds differently from 8 on).
- :func:`py_hypot`: ``math.hypot(x, y)`` of CPython 3.10/3.11 (an error-compensated sum of the
  squares with one Newton correction; C's ``hypot`` rounds differently).

tests/test_pyfloat.py checks each against Python's own on random and edge-case values.
"""

from __future__ import annotations

import math
from typing import Any

import llvmlite.binding as llvm
import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.core.extending import intrinsic

_POW = "powf64" if llvm.address_of_symbol("powf64") else "pow"
_c_pow: Any = types.ExternalFunction(_POW, types.float64(types.float64, types.float64))


@numba.njit(cache=True)
def cpow(x: float, y: float) -> float:
    """``x ** y`` as Python computes it for floats (C's ``pow``)."""
    return _c_pow(x, y)


@intrinsic
def fma(typingctx, a, b, c):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN201
    """``a b + c`` rounded once (LLVM's ``llvm.fma.f64``)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # type: ignore[no-untyped-def]  # noqa: ANN001, ANN202
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@numba.njit(cache=True)
def dot2(a0: float, a1: float, b0: float, b1: float) -> float:
    """NumPy's ``np.dot`` of ``(a0, a1)`` and ``(b0, b1)``: ``fma(a1, b1, a0 b0)``."""
    return fma(a1, b1, a0 * b0)  # type: ignore[call-arg]


@numba.njit(cache=True)
def _block(a: Any, lo: int, n: int) -> float:
    """NumPy's pairwise sum of ``a[lo:lo + n]`` for ``n <= 128`` (``umath``'s ``pairwise_sum``)."""
    if n < 8:
        r = 0.0
        for i in range(lo, lo + n):
            r += a[i]
        return r
    acc = np.empty(8)
    for j in range(8):
        acc[j] = a[lo + j]
    m = n - n % 8
    for i in range(8, m, 8):
        for j in range(8):
            acc[j] += a[lo + i + j]
    res = ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
    for i in range(m, n):
        res += a[lo + i]
    return res


@numba.njit(cache=True)
def np_sum(a: Any) -> float:
    """``a.sum()`` of a contiguous float64 vector ``(n,)`` as NumPy rounds it (0.0 when empty):
    above 128 values NumPy halves the range (the first half a multiple of 8) and adds the two
    halves' sums; walked here with a stack (numba's cache does not keep recursive functions)."""
    n = a.size
    if n <= 128:
        return _block(a, 0, n)
    los = np.empty(64, dtype=np.int64)
    ns = np.empty(64, dtype=np.int64)
    st = np.zeros(64, dtype=np.int64)  # 0: new, 1: left half summed, 2: both halves summed
    vals = np.empty(64)
    sp, vp = 1, 0
    los[0], ns[0] = 0, n
    while sp > 0:
        lo, m, s = los[sp - 1], ns[sp - 1], st[sp - 1]
        if m <= 128:
            sp -= 1
            vals[vp] = _block(a, lo, m)
            vp += 1
            continue
        n2 = m // 2
        n2 -= n2 % 8
        if s == 2:
            sp -= 1
            vals[vp - 2] = vals[vp - 2] + vals[vp - 1]
            vp -= 1
            continue
        st[sp - 1] = s + 1
        los[sp], ns[sp], st[sp] = (lo, n2, 0) if s == 0 else (lo + n2, m - n2, 0)
        sp += 1
    return vals[0]


_T27 = 134217729.0  # 2^27 + 1: splits a double into two halves whose products are exact


@numba.njit(cache=True)
def py_hypot(x: float, y: float) -> float:
    """``math.hypot(x, y)`` of CPython 3.10/3.11, bit for bit."""
    a, b = abs(x), abs(y)
    if np.isinf(a) or np.isinf(b):
        return np.inf
    if np.isnan(a) or np.isnan(b):
        return np.nan
    mx = max(a, b)
    if mx == 0.0:
        return mx
    _, max_e = math.frexp(mx)
    csum, frac1, frac2, frac3 = 1.0, 0.0, 0.0, 0.0
    if max_e < -1023:  # the scale 2^-max_e would overflow: divide by the largest instead
        for v in (a, b):
            q = v / mx
            q = q * q
            old = csum
            csum += q
            frac1 += (old - csum) + q
        return mx * np.sqrt(csum - 1.0 + frac1)
    scale = math.ldexp(1.0, -max_e)
    for v in (a, b):
        q = v * scale
        t = q * _T27
        hi = t - (t - q)
        lo = q - hi
        q = hi * hi
        old = csum
        csum += q
        frac1 += (old - csum) + q
        q = 2.0 * hi * lo
        old = csum
        csum += q
        frac2 += (old - csum) + q
        frac3 += lo * lo
    h = np.sqrt(csum - 1.0 + (frac1 + frac2 + frac3))
    t = h * _T27
    hi = t - (t - h)
    lo = h - hi
    q = -hi * hi
    old = csum
    csum += q
    frac1 += (old - csum) + q
    q = -2.0 * hi * lo
    old = csum
    csum += q
    frac2 += (old - csum) + q
    q = -lo * lo
    old = csum
    csum += q
    frac3 += (old - csum) + q
    q = csum - 1.0 + (frac1 + frac2 + frac3)
    return (h + q / (2.0 * h)) / scale
