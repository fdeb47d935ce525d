"""The papers' metrics as pure functions (paper A: template distance; paper B: RMSE)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from iakt_cli.errors import ShapeError


def polyline_distance(
    P: NDArray[np.float64], corners: NDArray[np.float64], closed: bool = True, planar: bool = True
) -> NDArray[np.float64]:
    """Distance [m] of each point ``P (n, 3)`` to the polyline through ``corners (k, 3)``.

    ``closed`` joins the last corner to the first (the square); ``planar`` measures in x-y only
    (the drawing plane), ignoring the tip's height.
    """
    C = corners if not closed else np.vstack([corners, corners[:1]])
    if planar:
        P = P[:, :2]
        C = C[:, :2]
    A, B = C[:-1], C[1:]
    AB = B - A
    L2 = np.einsum("ij,ij->i", AB, AB)
    proj = np.einsum("nij,ij->ni", P[:, None, :] - A[None], AB)
    # a zero-length segment (a repeated corner, a template closed by hand) is its point A
    s = np.clip(np.divide(proj, L2[None], out=np.zeros_like(proj), where=L2[None] > 0), 0.0, 1.0)
    Q = A[None] + s[..., None] * AB[None]
    return np.linalg.norm(P[:, None, :] - Q, axis=2).min(axis=1)


def template_distance(P: NDArray[np.float64], corners: NDArray[np.float64]) -> dict[str, float]:
    """Mean, SD and max distance [mm] of a path ``P (n, 3)`` [m] from the closed template."""
    d = polyline_distance(P, corners) * 1e3
    if d.size == 0:
        return {"mean": float("nan"), "sd": float("nan"), "max": float("nan"), "n": 0}
    return {
        "mean": float(d.mean()),
        "sd": float(d.std(ddof=1)) if d.size > 1 else 0.0,
        "max": float(d.max()),
        "n": int(d.size),
    }


def rmse(A: NDArray[np.float64], B: NDArray[np.float64]) -> float:
    """Root-mean-square of the row-wise Euclidean distance between ``A, B: (n, d)``."""
    return float(np.sqrt(np.mean(np.sum((A - B) ** 2, axis=1))))


def quat_angle(Q1: NDArray[np.float64], Q2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation angle [rad] between unit quaternions ``(n, 4)`` row by row (sign-invariant).

    :class:`ShapeError` for a zero quaternion (it is no orientation)."""
    n = np.linalg.norm(Q1, axis=1) * np.linalg.norm(Q2, axis=1)
    if not np.all(n > 0):
        i = int(np.argmin(n > 0))
        raise ShapeError(f"orientation sample {i + 1} is a zero quaternion (qw = qx = qy = qz = 0)")
    d = np.abs(np.einsum("ij,ij->i", Q1, Q2)) / n
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def resample_by_time(
    t_src: NDArray[np.float64], V: NDArray[np.float64], t_dst: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Linear interpolation of ``V (n, c)`` from ``t_src`` onto ``t_dst`` (held at the ends)."""
    return np.column_stack([np.interp(t_dst, t_src, V[:, j]) for j in range(V.shape[1])])
