"""DTW against a brute-force dynamic programme, and the crosswarping invariants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iakt_cli.dtw import _band_limits, _dtw_kernel, band_radius, crosswarp, dtw_align, warp_to_reference
from iakt_cli.errors import ShapeError


def brute_force_dtw(A, B, r=-1):
    """Plain O(nm) DP with a full cost matrix (the oracle)."""
    n, m = len(A), len(B)
    lo = min(0, n - m) - r
    hi = max(0, n - m) + r
    D = np.full((n + 1, m + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            if r >= 0 and not (lo <= (i - 1) - (j - 1) <= hi):
                continue
            c = np.abs(A[i - 1] - B[j - 1]).sum()
            D[i, j] = c + min(D[i - 1, j - 1], D[i - 1, j], D[i, j - 1])
    return D[n, m]


def path_cost(A, B, path):
    return float(np.abs(A[path[:, 0]] - B[path[:, 1]]).sum())


def check_path(path, n, m):
    assert tuple(path[0]) == (0, 0)
    assert tuple(path[-1]) == (n - 1, m - 1)
    steps = np.diff(path, axis=0)
    assert np.all(steps >= 0), "path not monotone"
    assert np.all(steps.max(axis=1) == 1), "path not continuous"


@pytest.mark.parametrize("seed", range(40))
def test_distance_and_path_equal_brute_force(seed):
    rng = np.random.default_rng(seed)
    n, m = rng.integers(2, 25, size=2)
    d = int(rng.integers(1, 4))
    A = rng.normal(size=(n, d))
    B = rng.normal(size=(m, d))
    window = None if seed % 2 == 0 else float(rng.uniform(0.0, 0.4))
    r = band_radius(n, m, window)
    res = dtw_align(A, B, window=window)
    ref = brute_force_dtw(A, B, r)
    assert math.isclose(res.distance, ref, rel_tol=1e-12, abs_tol=1e-12)
    check_path(res.path, n, m)
    # the path's own cost is the distance (paths may differ on ties, costs may not)
    assert math.isclose(path_cost(A, B, res.path), ref, rel_tol=1e-12, abs_tol=1e-12)
    if r >= 0:
        diff = res.path[:, 0] - res.path[:, 1]
        assert diff.min() >= min(0, n - m) - r and diff.max() <= max(0, n - m) + r


@pytest.mark.parametrize("seed", range(12))
def test_strips_of_any_height_equal_brute_force(seed):
    """The kernel cuts the rows into strips (512 rows in use, more than these series have):
    strips of a few rows exercise the hand-over of each strip's last row to the next."""
    rng = np.random.default_rng(100 + seed)
    n, m = (int(v) for v in rng.integers(2, 40, size=2))
    d = int(rng.integers(1, 5))
    A = rng.normal(size=(n, d))
    B = rng.normal(size=(m, d))
    window = None if seed % 3 == 0 else (0.0 if seed % 3 == 1 else float(rng.uniform(0.0, 0.4)))
    r = band_radius(n, m, window)
    lo, hi = _band_limits(n, m, r)
    ref = brute_force_dtw(A, B, r)
    for height in (1, 2, 3, 7, n):
        dist, path = _dtw_kernel(np.ascontiguousarray(A.T), np.ascontiguousarray(B[::-1].T), lo, hi, height)
        assert math.isclose(dist, ref, rel_tol=1e-12, abs_tol=1e-12)
        check_path(path, n, m)
        assert math.isclose(path_cost(A, B, path), ref, rel_tol=1e-12, abs_tol=1e-12)
        diff = path[:, 0] - path[:, 1]
        assert diff.min() >= lo and diff.max() <= hi


def test_against_dtw_python_cityblock_symmetric1():
    dtw = pytest.importorskip("dtw")
    rng = np.random.default_rng(7)
    for _ in range(10):
        A = np.cumsum(rng.normal(size=(60, 3)), axis=0)
        B = np.cumsum(rng.normal(size=(45, 3)), axis=0)
        ref = dtw.dtw(A, B, dist_method="cityblock", step_pattern="symmetric1").distance
        assert math.isclose(dtw_align(A, B).distance, ref, rel_tol=1e-10)


def test_identical_series_align_to_identity():
    rng = np.random.default_rng(3)
    A = np.cumsum(rng.normal(size=(200, 3)), axis=0)
    res = dtw_align(A, A)
    assert res.distance == 0.0
    np.testing.assert_array_equal(res.path[:, 0], res.path[:, 1])


def test_time_stretched_copy_aligns_within_one_sample():
    t = np.linspace(0.0, 1.0, 400)
    f = lambda s: np.stack([np.sin(2 * np.pi * s), np.cos(3 * s), s**2], axis=1)  # noqa: E731
    A = f(t)
    warp = lambda s: 0.1 + 0.8 * (s + 0.15 * np.sin(np.pi * s)) / 1.0  # noqa: E731
    tb = np.linspace(0.0, 1.0, 300)
    B = f(np.clip(warp(tb), 0, 1))
    res = dtw_align(A, B)
    W = warp_to_reference(res.path, np.c_[tb], len(A))
    # every reference sample i at time t[i] should be paired with the B sample whose warped time
    # equals t[i]: recover that by inverting the warp numerically
    inv = np.interp(t, warp(tb), tb)
    inside = (t > warp(tb)[0] + 0.01) & (t < warp(tb)[-1] - 0.01)
    dt_b = tb[1] - tb[0]
    assert np.max(np.abs(W[inside, 0] - inv[inside])) <= 1.0 * dt_b + 1e-12


def test_warp_keeps_reference_length_and_averages_intervals():
    path = np.array([[0, 0], [0, 1], [1, 2], [2, 3], [2, 4]])
    data = np.arange(5.0)[:, None]
    out = warp_to_reference(path, data, 3)
    np.testing.assert_allclose(out[:, 0], [0.5, 2.0, 3.5])


def test_quaternions_averaged_sign_consistently():
    q = np.array([0.9, 0.1, np.sqrt(1 - 0.82), 0.0])
    data = np.stack([q, -q])  # same rotation, opposite hemispheres
    path = np.array([[0, 0], [0, 1]])
    out = warp_to_reference(path, data, 1, quat_cols=(0, 4))
    np.testing.assert_allclose(np.abs(out[0]), np.abs(q), atol=1e-12)
    assert math.isclose(np.linalg.norm(out[0]), 1.0)


def test_crosswarp_common_base_and_identical_reference():
    rng = np.random.default_rng(11)
    t3 = np.linspace(0, 1, 150)
    demos = []
    for n in (170, 130, 150):
        s = np.sort(rng.uniform(0, 1, n))
        s[0], s[-1] = 0.0, 1.0
        pos = np.stack([np.sin(2 * np.pi * s), np.cos(2 * np.pi * s), 0 * s], 1)
        demos.append(np.c_[pos, rng.normal(size=(n, 1))])  # a force channel rides along
    demos[2] = np.c_[np.stack([np.sin(2 * np.pi * t3), np.cos(2 * np.pi * t3), 0 * t3], 1), np.zeros(150)]
    res = crosswarp(demos)
    assert [a.shape for a in res.aligned] == [(150, 4)] * 3
    np.testing.assert_array_equal(res.aligned[2], demos[2])  # t31'' == t32'' == t3
    for k in (0, 1):
        # averaging never adds cost: sum_i |R_i - mean_j D_j| <= DTW distance (triangle inequality)
        assert res.distances_after[k] <= res.distances_before[k] + 1e-9
        err = np.abs(res.aligned[k][:, :3] - demos[2][:, :3]).sum(axis=1)
        assert err.mean() < 0.05
        # forces moved with their position samples: each aligned force is a mean of input forces
        assert res.aligned[k][:, 3].min() >= demos[k][:, 3].min() - 1e-12


@pytest.mark.parametrize(
    "A,B,msg",
    [
        (np.zeros((5, 3)), np.zeros((5, 2)), "dimensions"),
        (np.zeros((1, 3)), np.zeros((5, 3)), "at least 2"),
        (np.zeros((0, 3)), np.zeros((5, 3)), "at least 2"),
        (np.array([[0, 0, np.nan], [1, 1, 1]]), np.zeros((5, 3)), "non-finite"),
    ],
)
def test_bad_input_named(A, B, msg):
    with pytest.raises(ShapeError, match=msg):
        dtw_align(A, B)
