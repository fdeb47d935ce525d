"""Compiled stand-ins for Python's and NumPy's float operations match them bit for bit
(iakt_cli.pyfloat): the logs of a demonstration must not change when a step moves into
compiled code."""

from __future__ import annotations

import math

import numpy as np

from iakt_cli.pyfloat import cpow, dot2, np_sum, py_hypot


def _same(a: float, b: float) -> bool:
    return (a == b and math.copysign(1.0, a) == math.copysign(1.0, b)) or (a != a and b != b)


def test_py_hypot_is_pythons_hypot_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    X = rng.standard_normal((100_000, 2)) * np.exp(rng.uniform(-40.0, 40.0, (100_000, 1)))
    edge = [(0.0, 0.0), (-0.0, 0.0), (5e-324, 1e-320), (1e-310, 3e-310), (1e308, 1e308),
            (math.inf, math.nan), (math.nan, 1.0), (-3.0, 4.0), (1.0, 1e-300)]  # fmt: skip
    bad = [(x, y) for x, y in [*X.tolist(), *edge] if not _same(py_hypot(x, y), math.hypot(x, y))]
    assert bad == []


def test_dot2_is_numpys_dot_of_two_vectors() -> None:
    rng = np.random.default_rng(12)
    A = rng.standard_normal((50_000, 4)) * np.exp(rng.uniform(-5.0, 5.0, (50_000, 1)))
    bad = [r for r in A if dot2(*r) != float(np.dot(r[:2], r[2:])) or dot2(*r) != float(r[:2] @ r[2:])]
    assert bad == []


def test_cpow_is_pythons_and_numpys_power() -> None:
    # LLVM's own x ** 2.0 is x * x, which glibc's pow differs from in ~1 case in 1000
    rng = np.random.default_rng(13)
    for y in (2.0, 3.0, 4.0, 5.0, 0.5, 2.5):
        S = rng.uniform(0.0, 1.0, 20_000)
        bad = [s for s in S.tolist() if cpow(s, y) != s**y or cpow(s, y) != float(np.float64(s) ** y)]
        assert bad == [], y


def test_np_sum_is_numpys_sum_bit_for_bit() -> None:
    # pairwise with eight lanes from 8 on, split above 128: a sum in order differs from n = 8 on
    rng = np.random.default_rng(14)
    bad = []
    for n in [*range(0, 140), 255, 256, 257, 300, 1001]:
        for _ in range(200):
            a = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 8, n)
            if np_sum(a) != float(a.sum()):
                bad.append(n)
    assert bad == []
    # and the check can tell the orders apart: adding in order differs from NumPy's on some
    differ = 0
    for _ in range(200):
        a = rng.standard_normal(20) * 10.0 ** rng.integers(-8, 8, 20)
        in_order = 0.0
        for v in a.tolist():
            in_order += v
        differ += in_order != float(a.sum())
    assert differ > 0
