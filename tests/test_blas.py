"""NumPy's own BLAS and LAPACK from compiled code (iakt_cli.robot.blas): NumPy's results bit for
bit, so the compiled inertia refresh changes no number of the Python one."""

from __future__ import annotations

import os

import mujoco
import numpy as np
import pytest

from iakt_cli import openblas
from iakt_cli.controller import inertia_sqrt, sqrtm_spd
from iakt_cli.procedures.workcell import make_workcell
from iakt_cli.robot import blas, mjc
from iakt_cli.robot.kinematics import operational_inertia, site_jacobian
from iakt_cli.tasks.square import SquareTask

pytestmark = pytest.mark.skipif(not blas.AVAILABLE, reason="NumPy is not built on its bundled OpenBLAS")


def test_product_and_inverse_are_numpys():
    rng = np.random.default_rng(7)
    for _ in range(3000):
        n, k = int(rng.integers(1, 9)), int(rng.integers(1, 9))
        A = rng.standard_normal((n, k)) * 10.0 ** rng.uniform(-3, 3)
        B = rng.standard_normal((n, k)) * 10.0 ** rng.uniform(-3, 3)
        assert np.array_equal(blas.gemm_nt(A, B), A @ B.T)
        S = A @ A.T + np.eye(n) * 10.0 ** rng.uniform(-8, 0)  # SPD, up to ill-conditioned
        assert np.array_equal(blas.inv(S), np.linalg.inv(S))
        G = rng.standard_normal((n, n))  # general, non-symmetric
        assert np.array_equal(blas.inv(G), np.linalg.inv(G))


def test_dot_and_norm_are_numpys():
    rng = np.random.default_rng(8)
    for _ in range(5000):
        n = int(rng.integers(1, 12))
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-4, 4)
        b = rng.standard_normal(n)
        assert blas.dot(a, b) == a.dot(b)
        assert np.sqrt(blas.dot(a, a)) == np.linalg.norm(a)


def test_matrix_times_vector_is_numpys():
    # the planing task's sole velocities (3 x nv Jacobians times qvel) among them
    rng = np.random.default_rng(10)
    for _ in range(3000):
        m, n = int(rng.integers(1, 9)), int(rng.integers(1, 40))
        A = rng.standard_normal((m, n)) * 10.0 ** rng.uniform(-4, 4)
        v = rng.standard_normal(n) * 10.0 ** rng.integers(-5, 5, n)
        assert np.array_equal(blas.matvec(A, v), A @ v)


def test_vector_times_matrix_is_numpys():
    rng = np.random.default_rng(9)
    for _ in range(400):
        n, k, d = int(rng.integers(1, 30)), int(rng.integers(1, 700)), int(rng.integers(1, 8))
        P = rng.standard_normal((n, k)) * 10.0 ** rng.uniform(-3, 3)
        W = rng.standard_normal((k, d))
        got = blas.rows_times(P, W)
        for i in range(n):
            assert np.array_equal(got[i], P[i] @ W)


def test_matrix_product_and_eigenvalues_are_numpys():
    rng = np.random.default_rng(10)
    for _ in range(2000):
        m, n, p = int(rng.integers(2, 9)), int(rng.integers(1, 9)), int(rng.integers(2, 9))
        A = rng.standard_normal((m, n)) * 10.0 ** rng.uniform(-3, 3)
        B = rng.standard_normal((n, p)) * 10.0 ** rng.uniform(-3, 3)
        assert np.array_equal(blas.gemm_nn(A, B), A @ B)
        S = rng.standard_normal((6, 6))
        S = S @ S.T * 10.0 ** rng.uniform(-3, 3)  # as the inertia's square root times itself
        assert np.array_equal(blas.gemm_nn(S, S), S @ S)
        G = rng.standard_normal((m, m)) * 10.0 ** rng.uniform(-3, 3)  # not symmetric: its lower half
        assert np.array_equal(blas.eigvalsh(G), np.linalg.eigvalsh(G))
        L = (S @ S)[:3, :3]
        assert np.array_equal(blas.eigvalsh(np.ascontiguousarray(L)), np.linalg.eigvalsh(L))
    # and against an independent truth: a diagonal matrix's eigenvalues, sorted
    assert np.array_equal(blas.eigvalsh(np.diag([3.0, -1.0, 2.0])), [-1.0, 2.0, 3.0])


def test_exp_is_numpys():
    rng = np.random.default_rng(11)
    x = np.concatenate([-rng.uniform(0.0, 0.5, 20000), rng.uniform(-745.0, 709.0, 20000)])
    got = np.array([blas.exp(v) for v in x])
    assert np.array_equal(got, np.exp(x))
    assert blas.exp(0.0) == 1.0 and blas.exp(-np.inf) == 0.0 and np.isnan(blas.exp(np.nan))


def test_singular_matrix_raises_as_numpy():
    S = np.ones((3, 3))
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.inv(S)
    with pytest.raises(np.linalg.LinAlgError):
        blas.inv(S)


def test_inertia_refresh_is_the_python_one():
    cell = make_workcell(SquareTask(), 0.8, "tool")
    m = cell.scene.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    J, X = np.zeros((6, m.nv)), np.zeros((6, m.nv))
    for _ in range(50):
        d.qpos[:7] = cell.q_start + rng.uniform(-0.3, 0.3, 7)
        d.qvel[:7] = rng.uniform(-1.0, 1.0, 7)
        mujoco.mj_step1(m, d)
        mp, dp = mjc.pointers(m, d)
        fast = inertia_sqrt(mp, dp, cell.tcp, J, X)
        ref = sqrtm_spd(operational_inertia(m, d, site_jacobian(m, d, cell.tcp)))
        assert np.array_equal(fast, ref)
        # and the inertia itself against an independent route: (J M^-1 J^T)^-1 with M dense
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, d, M)
        Jr = site_jacobian(m, d, cell.tcp)
        lam = np.linalg.inv(Jr @ np.linalg.solve(M, Jr.T))
        np.testing.assert_allclose(fast @ fast, lam, rtol=1e-6, atol=1e-9 * np.abs(lam).max())


_FIT = """
import hashlib, sys
import numpy as np
from iakt_cli import openblas
from iakt_cli.dmp import DMPParams, fit_dmp
if sys.argv[1] == "one":  # as an unpinned process on a one-core machine
    openblas.set_threads(openblas.library(), "scipy_openblas_set_num_threads64_", 1)
t = np.linspace(0, 9, 9000)
Y = np.column_stack([np.sin(t * k) * (1 + 0.1 * k) + 0.01 * np.cos(7 * t * k) for k in range(1, 9)])
d = fit_dmp([Y, Y * 1.01, Y * 0.99], 1e-3, DMPParams(n_weights=500))
print(hashlib.md5(d.weights.tobytes()).hexdigest(), openblas.numpy_threads())
"""


@pytest.mark.skipif(openblas.numpy_threads() is None, reason="NumPy without its bundled OpenBLAS")
def test_a_one_thread_machine_learns_this_machines_model(tmp_path):
    # NumPy's OpenBLAS rounds a fit's large products differently on one thread: the package runs
    # it on two whatever the machine says (OPENBLAS_NUM_THREADS=1 stands for a one-core machine)
    import subprocess
    import sys

    def fit(how: str, env: dict[str, str]) -> tuple[str, str]:
        out = subprocess.run(
            [sys.executable, "-c", _FIT, how], env=env, capture_output=True, text=True, check=True
        )
        digest, threads = out.stdout.split()
        return digest, threads

    env = dict(os.environ)
    here = fit("pinned", env)
    one_core = fit("pinned", {**env, "OPENBLAS_NUM_THREADS": "1"})
    unpinned = fit("one", {**env, "OPENBLAS_NUM_THREADS": "1"})
    assert here[1] == one_core[1] == "2" and unpinned[1] == "1"
    assert one_core[0] == here[0]
    assert unpinned[0] != here[0]  # what the pin prevents (the check can tell them apart)
