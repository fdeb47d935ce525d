"""The plane's cutting model: small pure functions (numba where they run every tick).

Geometry, not a declared depth: the blade's edge is a straight line across the sole. Where it
crosses each row of the plank's height field (:mod:`iakt_cli.tasks.plank`) its height is
compared with the uncut wood just ahead of it (the next grid column in the cutting direction);
the chip thickness is how far the wood stands above the edge there, ``h = max(0, s - z_edge)``.
With the sole's toe and heel on the wood that is the blade's projection below the sole; a tilted
sole lifts the edge out or rotates it in (PHYSICAL.md, "Cutting depth is geometric").

Forces (PHYSICAL.md, "Wood planing"; Woodson 1979, Kato & Kawai): per metre of engaged edge the
parallel (cutting) force is ``f0 + K_C h``, scaled by the local density over ``RHO_REF``; the
normal force is ``NORMAL_RATIO`` of it and pulls the edge into the wood. ``f0`` (the edge's
ploughing force) builds up over the first ``H_EDGE`` of chip, the size of a sharp edge's radius,
so the force is continuous in ``h``. The parallel force resists the edge's motion along the
plank; below a regularisation speed ``v_reg`` it falls linearly to zero (the regularised onset
of cutting, as Coulomb friction is regularised), so a plane pushed with less than the chip needs
creeps instead of cutting: a stall is what a deep chip does to the hand's push, not a rule.
``v_reg`` is ``V_CUT`` unless the force is applied explicitly, once per control period ``dt``, to
a tool of apparent mass ``m``: the linear part then acts as a damper ``F_c / v_reg`` that must
stay below ``m / (2 dt)`` to be stable, so ``v_reg >= 2 F_c dt / m`` (:func:`regularisation`).
"""

from __future__ import annotations

import numba
import numpy as np
from numpy.typing import NDArray

F0 = 400.0  # [N/m] 0.4 N/mm: PHYSICAL.md f0 = 0.2-0.6 N/mm, the middle (pine along the grain, est.)
K_C = 14.0e6  # [N/m^2] 14 N/mm^2: PHYSICAL.md k_c = 8-20 N/mm^2, the middle (est.)
NORMAL_RATIO = 0.3  # PHYSICAL.md: normal = -(0.2-0.4) x parallel, into the wood; the middle
RHO_REF = 500.0  # [kg/m^3] the density the f0, K_C values refer to: pine's 450-550, the middle
H_EDGE = 1.0e-5  # [m] f0 ramps in over a sharp edge's radius, 10 um (est.)
V_CUT = 0.005  # [m/s] below this speed the cutting force falls linearly to 0 (est.)


@numba.njit(cache=True)
def force_per_width(h: float, rho_ratio: float) -> float:
    """Parallel cutting force per metre of edge [N/m] for chip thickness ``h`` [m] in wood of
    relative density ``rho_ratio``; 0 for ``h <= 0``."""
    if h <= 0.0:
        return 0.0
    return (F0 * min(1.0, h / H_EDGE) + K_C * h) * rho_ratio


@numba.njit(cache=True)
def edge_rows(
    e0: NDArray[np.float64], b: NDArray[np.float64], half_width: float, y_rows: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where the edge line ``e0 + s b`` (centre ``e0 (3,)`` [m], unit direction ``b (3,)``,
    ``|s| <= half_width``) crosses the rows ``y_rows (n,)`` [m]: ``x, z (n,)`` [m], NaN where the
    edge does not reach a row."""
    n = y_rows.shape[0]
    x = np.full(n, np.nan)
    z = np.full(n, np.nan)
    if abs(b[1]) < 1e-9:
        return x, z
    for r in range(n):
        s = (y_rows[r] - e0[1]) / b[1]
        if abs(s) <= half_width:
            x[r] = e0[0] + s * b[0]
            z[r] = e0[2] + s * b[2]
    return x, z


@numba.njit(cache=True)
def chip_thickness(
    surface: NDArray[np.float64], near: float, dx: float, x: NDArray[np.float64], z: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Chip thickness ``h (n,)`` [m] per row: the uncut surface at the next column ahead of the
    edge (``+x``) above the edge height ``z``; 0 where the edge is off the plank or above the
    wood. Also that column ``(n,)`` (-1 off the plank)."""
    n_row, n_col = surface.shape
    h = np.zeros(n_row)
    col = np.full(n_row, -1, dtype=np.int64)
    for r in range(n_row):
        if np.isnan(x[r]):
            continue
        u = (x[r] - near) / dx
        if u < 0.0 or u > n_col - 1:
            continue
        c = int(np.ceil(u))
        col[r] = c
        h[r] = max(0.0, surface[r, c] - z[r])
    return h, col


@numba.njit(cache=True)
def coulomb(v_t: NDArray[np.float64], N: float, mu: float, v_reg: float) -> NDArray[np.float64]:
    """Regularised Coulomb friction ``(3,)`` [N] against the sliding velocity ``v_t (3,)`` [m/s]
    of a contact carrying the normal force ``N`` [N]: ``-mu N v_t / max(|v_t|, v_reg)``."""
    speed = np.sqrt(v_t[0] ** 2 + v_t[1] ** 2 + v_t[2] ** 2)
    return -mu * max(N, 0.0) * v_t / max(speed, v_reg)


def regularisation(Fc: float, dt: float, m: float) -> float:
    """The regularisation speed [m/s] for a chip force ``Fc`` [N] applied every ``dt`` [s] to an
    apparent mass ``m`` [kg] (module docstring)."""
    return max(V_CUT, 2.0 * Fc * dt / m)


@numba.njit(cache=True)
def chip_forces(
    h: NDArray[np.float64],
    wy: NDArray[np.float64],
    rho_ratio: NDArray[np.float64],
    v_along: float,
    v_reg: float = V_CUT,
) -> tuple[float, float, float]:
    """``(F_c, f_parallel, f_normal)`` [N]: the force the chip needs, the parallel force on the
    edge along the plank (against ``v_along`` [m/s], linear below ``v_reg`` [m/s]) and the
    normal force (< 0: into the wood), for rows of chip ``h (n,)`` [m], row widths ``wy (n,)``
    [m], relative densities ``(n,)``."""
    Fc = 0.0
    for r in range(h.shape[0]):
        Fc += wy[r] * force_per_width(h[r], rho_ratio[r])
    s = min(1.0, max(-1.0, v_along / v_reg))
    f_par = -Fc * s
    return Fc, f_par, -NORMAL_RATIO * abs(f_par)
