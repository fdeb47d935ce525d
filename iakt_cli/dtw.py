"""Dynamic time warping with an L1 local distance, and IAKT's crosswarping (paper A, IV-C).

Pure functions, arrays in and arrays out:

- :func:`dtw_align` — exact DTW (symmetric1 step pattern: diagonal, vertical and horizontal
  steps, each adding the local cost once) of two ``(n, d)`` series with the L1 local distance
  ``sum_k |a_k - b_k|``; returns the accumulated distance and the warping path.
- :func:`warp_to_reference` — 1:1 resampling of a demonstration onto the reference's time base:
  where several samples map onto one reference sample, their average is stored (paper A).
  Every channel moves with its position sample; quaternion columns are averaged sign-consistently.
- :func:`crosswarp` — the three-demonstration crosswarping of paper A, and its generalization.

The band (Sakoe-Chiba, ``window`` as a fraction of the longer series) admits the cells with
``i - j`` in ``[min(0, n - m) - r, max(0, n - m) + r]``, ``r = ceil(window * max(n, m))``, so a
path from ``(0, 0)`` to ``(n-1, m-1)`` always exists even when the lengths differ.

Memory: the traceback keeps one byte per cell of the band (``(n, m)`` uint8 without a band), the
accumulated costs only two rows of float64, so 10,000 x 9,500 needs about 95 MB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from iakt_cli.checks import check_trajectory
from iakt_cli.dmp_quat import same_hemisphere
from iakt_cli.errors import ShapeError

_DIAG, _UP, _LEFT = 0, 1, 2


@dataclass(frozen=True)
class DTWResult:
    """Result of :func:`dtw_align`.

    distance: accumulated L1 cost along the optimal path [units of the input].
    path: ``(L, 2)`` int64, pairs ``(i, j)`` of indices into ``A`` and ``B``, from ``(0, 0)`` to
    ``(n-1, m-1)``, monotone and continuous.
    """

    distance: float
    path: NDArray[np.int64]


def band_radius(n: int, m: int, window: float | None) -> int:
    """Band half-width ``r`` in samples for a window fraction (``None`` → no band, ``-1``)."""
    if window is None:
        return -1
    if not (0.0 <= window <= 1.0) or not math.isfinite(window):
        raise ShapeError(f"window must be a fraction in [0, 1], got {window}")
    return int(math.ceil(window * max(n, m)))


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _local_costs(
    A: np.ndarray, BT: np.ndarray, i: int, jlo: int, jhi: int, out: np.ndarray
) -> None:  # pragma: no cover
    d = A.shape[1]
    for j in range(jlo, jhi + 1):
        out[j] = 0.0
    for k in range(d):
        a = A[i, k]
        for j in range(jlo, jhi + 1):
            out[j] += abs(a - BT[k, j])


@numba.njit(cache=True, nogil=True, boundscheck=False)
def _dtw_kernel(A: np.ndarray, BT: np.ndarray, r: int) -> tuple[float, np.ndarray]:  # pragma: no cover
    """Row-by-row DP. ``prev``/``cur`` are shifted by one: index ``j + 1`` holds column ``j`` and
    index 0 is an inf sentinel, so the first column needs no branch."""
    n = A.shape[0]
    m = BT.shape[1]
    inf = np.inf
    prev = np.full(m + 1, inf)
    cur = np.full(m + 1, inf)
    cost = np.empty(m)
    if r < 0:
        lo_off = -m
        hi_off = n
        width = m
    else:
        lo_off = min(0, n - m) - r  # i - j >= lo_off  ->  j <= i - lo_off
        hi_off = max(0, n - m) + r  # i - j <= hi_off  ->  j >= i - hi_off
        width = min(m, hi_off - lo_off + 1)
    # the traceback keeps one byte per cell of the band: row i stores column j at j - base(i)
    back = np.empty((n, width), dtype=np.uint8)
    banded = r >= 0 and width < m
    # row 0: only horizontal steps
    jhi = min(m - 1, 0 - lo_off)
    _local_costs(A, BT, 0, 0, jhi, cost)
    acc = 0.0
    for j in range(0, jhi + 1):
        acc += cost[j]
        prev[j + 1] = acc
        back[0, j - (max(0, 0 - hi_off) if banded else 0)] = 2
    back[0, 0] = 0
    for i in range(1, n):
        jlo = max(0, i - hi_off)
        jhi = min(m - 1, i - lo_off)
        base = jlo if banded else 0
        _local_costs(A, BT, i, jlo, jhi, cost)
        # guards: the bands of consecutive rows shift by at most one cell, so these are the only
        # cells outside row i's band that row i + 1 reads
        cur[jlo] = inf
        if jhi + 2 <= m:
            cur[jhi + 2] = inf
        left = inf
        for j in range(jlo, jhi + 1):
            # min(diagonal, vertical) does not depend on this row, so the serial chain through
            # ``left`` is one compare and one add per cell
            dg = prev[j]
            up = prev[j + 1]
            du = up if up < dg else dg
            code = np.uint8(1) if up < dg else np.uint8(0)
            if left < du:
                du = left
                code = np.uint8(2)
            left = cost[j] + du
            cur[j + 1] = left
            back[i, j - base] = code
        tmp = prev
        prev = cur
        cur = tmp
    dist = prev[m]
    path = np.empty((n + m, 2), dtype=np.int64)
    i = n - 1
    j = m - 1
    L = 0
    while True:
        path[L, 0] = i
        path[L, 1] = j
        L += 1
        if i == 0 and j == 0:
            break
        code = back[i, j - (max(0, i - hi_off) if banded else 0)]
        if code == 0:
            i -= 1
            j -= 1
        elif code == 1:
            i -= 1
        else:
            j -= 1
    return float(dist), path[:L][::-1].copy()


def dtw_align(
    A: ArrayLike, B: ArrayLike, window: float | None = None, names: tuple[str, str] = ("A", "B")
) -> DTWResult:
    """Exact L1 DTW between ``A: (n, d)`` and ``B: (m, d)`` [any consistent unit].

    ``window``: Sakoe-Chiba band as a fraction of ``max(n, m)`` (``None``: no band).
    Raises :class:`ShapeError` on mismatched dimensions, NaN/inf or fewer than 2 samples.
    """
    a = check_trajectory(A, names[0])
    b = check_trajectory(B, names[1])
    if a.shape[1] != b.shape[1]:
        raise ShapeError(f"{names[0]} has {a.shape[1]} dimensions but {names[1]} has {b.shape[1]}")
    r = band_radius(a.shape[0], b.shape[0], window)
    dist, path = _dtw_kernel(np.ascontiguousarray(a), np.ascontiguousarray(b.T), r)
    return DTWResult(distance=float(dist), path=path)


def warp_to_reference(
    path: NDArray[np.int64],
    data: NDArray[np.float64],
    n_ref: int,
    quat_cols: tuple[int, int] | None = None,
) -> NDArray[np.float64]:
    """Resample ``data: (m, c)`` (the non-reference series, all channels) onto the reference.

    ``path``: ``(L, 2)`` pairs ``(i_ref, j_data)`` from :func:`dtw_align` with the reference first.
    Returns ``(n_ref, c)``: row ``i`` is the mean of every ``data`` row that the path pairs with
    reference sample ``i`` (the paper's 1:1 rule). ``quat_cols=(start, stop)`` marks four
    quaternion columns that are averaged sign-consistently and renormalized.
    """
    i_ref = path[:, 0]
    rows = data[path[:, 1]].copy()
    if quat_cols is not None:
        a, b = quat_cols
        # flip each quaternion into the hemisphere of its predecessor along the path
        rows[:, a:b] = same_hemisphere(rows[:, a:b])
    counts = np.bincount(i_ref, minlength=n_ref).astype(np.float64)
    out = np.zeros((n_ref, data.shape[1]))
    np.add.at(out, i_ref, rows)
    out /= counts[:, None]
    if quat_cols is not None:
        a, b = quat_cols
        norms = np.linalg.norm(out[:, a:b], axis=1, keepdims=True)
        out[:, a:b] /= np.where(norms > 0.0, norms, 1.0)
    return out


@dataclass(frozen=True)
class CrosswarpResult:
    """Outcome of :func:`crosswarp`.

    aligned: list of ``(n_ref, c)`` arrays, one per input demonstration, in input order, all on
    the reference's time base (the reference itself appears once, as ``t31''`` = ``t32''``).
    distances_before / distances_after: DTW distances of each non-reference demo to the reference
    before and after alignment (after = sum of L1 sample distances on the common time base).
    path_lengths: warping path length of each non-reference demo's first pass.
    """

    aligned: list[NDArray[np.float64]]
    reference: int
    distances_before: dict[int, float]
    distances_after: dict[int, float]
    path_lengths: dict[int, int]


def crosswarp(
    demos: list[NDArray[np.float64]],
    reference: int = -1,
    window: float | None = None,
    cross: bool = True,
    pos_cols: slice = slice(0, 3),
    quat_cols: tuple[int, int] | None = None,
) -> CrosswarpResult:
    """Align demonstrations ``demos[k]: (n_k, c)`` onto the reference's time base.

    Positions (``pos_cols``) drive the alignment; all other channels move with their samples.

    Paper A's crosswarping for ``t1, t2, t3`` (reference ``t3``): (1) ``t1 -> t3`` and
    ``t2 -> t3`` give ``t1'``, ``t31'`` and ``t2'``, ``t32'``; (2) ``t1'`` is aligned with ``t32'``
    and ``t2'`` with ``t31'``. Under the 1:1 rule the reference keeps its own time base in every
    pass, so ``t31' = t32' = t3`` and ``t31'' = t32''``; pass (2) re-aligns the once-warped demos,
    which removes residual plateaus the first averaging left. For ``K != 3`` demonstrations the same
    two passes are applied to every non-reference demonstration; ``cross=False`` keeps pass (1).
    """
    if len(demos) < 2:
        raise ShapeError(f"alignment needs at least 2 demonstrations, got {len(demos)}")
    K = len(demos)
    ref = reference % K
    R = demos[ref]
    n_ref = R.shape[0]
    aligned: list[NDArray[np.float64]] = []
    before: dict[int, float] = {}
    after: dict[int, float] = {}
    plen: dict[int, int] = {}
    for k, D in enumerate(demos):
        if k == ref:
            aligned.append(R.copy())
            continue
        res = dtw_align(R[:, pos_cols], D[:, pos_cols], window, names=(f"demo {ref + 1}", f"demo {k + 1}"))
        before[k] = res.distance
        plen[k] = int(res.path.shape[0])
        W = warp_to_reference(res.path, D, n_ref, quat_cols)
        if cross:
            res2 = dtw_align(R[:, pos_cols], W[:, pos_cols], window)
            W = warp_to_reference(res2.path, W, n_ref, quat_cols)
        after[k] = float(np.abs(W[:, pos_cols] - R[:, pos_cols]).sum())
        aligned.append(W)
    return CrosswarpResult(aligned, ref, before, after, plen)
