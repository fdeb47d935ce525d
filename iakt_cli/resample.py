"""Resampling: the one place iakt interpolates a signal onto another grid.

Linear interpolation, held at the ends (``numpy.interp``'s rule), column by column. Used to put
a recording on a uniform time grid before learning, a reenactment on its reference's clock for an
unaligned RMSE, and a path on a uniform arc-length grid for the turn onset.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def resample(
    s_src: NDArray[np.float64], V: NDArray[np.float64], s_dst: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``V (n, c)`` given at increasing ``s_src (n,)`` (time [s] or arc length [m]), linearly
    interpolated at ``s_dst (m,)``; ``(m, c)``. Outside ``s_src`` the end values are held."""
    V = np.asarray(V, dtype=np.float64)
    if V.ndim != 2 or len(V) != len(s_src):
        raise ValueError(f"resample: V must be (n, c) with n = len(s_src) = {len(s_src)}, got {V.shape}")
    return np.column_stack([np.interp(s_dst, s_src, V[:, j]) for j in range(V.shape[1])])


def uniform_grid(
    t: NDArray[np.float64], V: NDArray[np.float64], rtol: float = 1e-3
) -> tuple[float, NDArray[np.float64]]:
    """The median step ``dt`` [s] of ``t (n,)`` and ``V (n, c)`` on the uniform grid from
    ``t[0]`` with that step (``V`` itself when ``t`` is already uniform within ``rtol``)."""
    dts = np.diff(t)
    dt = float(np.median(dts))
    if np.allclose(dts, dt, rtol=rtol, atol=1e-9):
        return dt, V
    tg = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return dt, resample(t, V, tg)
