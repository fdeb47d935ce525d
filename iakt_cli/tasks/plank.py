"""The pine plank of paper B: its worked face as a height field, drawn from a seed, and the wood
the plane's edge removes from it.

The plank (1000 x 90 x 20 mm, paper B) is clamped horizontally on edge: its 1000 x 20 mm face
points up, along world x from ``near`` to ``near + 1 m``, centred on y = 0. The face is a grid
of heights ``surface (NROW, NCOL)`` [m, world z]: rows across the face (y), columns along it (x),
row-major like MuJoCo's ``hfield_data`` (row ``r`` at ``y = -W/2 + r dy``, column ``c`` at
``x = near + c dx``). The grid is written into the model's height field (normalised to
``[0, 1]`` of its elevation range) so that the sole's MuJoCo contact meets the planed surface.

What the seed draws (each "(est.)" in docs/PARAMETERS.md): slight unevenness along the length (a
smooth random profile), a twist (the face's cross slope changes linearly along the length) and
the wood's density along the length (mean in pine's 450-550 kg/m^3, PHYSICAL.md, with a smooth
variation for early/late wood and knots).

Volume and mass: every cell has a trapezoid area weight ``wx[c] wy[r]`` (half weights on the
borders), so the weights sum to the face's area; lowering a cell by ``d`` removes
``d wx wy`` [m^3] and ``rho[c] d wx wy`` [kg].
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

PLANK_LENGTH = 1.0  # [m] paper B: 1000 x 90 x 20 mm
PLANK_DEPTH = 0.09  # [m] vertical extent (clamped on edge)
PLANK_WIDTH = 0.02  # [m] the worked face's width
NCOL = 1001  # columns along the plank: 1 mm spacing (est.: finer than a 0.1 mm chip's length scale
#              is not needed; 1 mm resolves the edge's path and the sole's contact)
NROW = 5  # rows across the 20 mm face: 5 mm spacing (resolves the twist and a tilted edge)
# Height field's elevation range and where the nominal surface sits in it: 3 mm of range with the
# face 2 mm above its bottom leaves 2 mm to plane away (about twenty 0.1 mm shavings) (est.).
ELEVATION = 0.003  # [m]
NOMINAL_LEVEL = 2.0 / 3.0
BASE_DEPTH = 0.005  # [m] the height field's solid base below the elevation range
# Drawn from the seed (est.: a sawn and planed board, "slight"):
UNEVEN_SD = 0.0001  # [m] SD of the smooth height profile along the length
UNEVEN_WAVELENGTHS = (0.12, 0.2, 0.35, 0.6)  # [m] its components
TWIST_MAX = np.deg2rad(0.5)  # [rad] the cross slope varies within +-TWIST_MAX/2 over the length
RHO_RANGE = (450.0, 550.0)  # [kg/m^3] pine (PHYSICAL.md); the plank's mean density
RHO_CV = 0.08  # relative SD of the density along the length (est.: rings, knots)
RHO_WAVELENGTHS = (0.03, 0.08, 0.25)  # [m]


@dataclass
class Plank:
    """One plank: ``surface (NROW, NCOL)`` [m], ``rho (NCOL,)`` [kg/m^3], grid origin
    ``near`` [m] (x of column 0), spacing ``dx, dy`` [m], nominal top ``z_top`` [m]."""

    surface: NDArray[np.float64]
    rho: NDArray[np.float64]
    near: float
    z_top: float
    dx: float
    dy: float

    @property
    def y_rows(self) -> NDArray[np.float64]:
        return -PLANK_WIDTH / 2 + self.dy * np.arange(self.surface.shape[0], dtype=np.float64)

    @property
    def wy(self) -> NDArray[np.float64]:
        return trapezoid_weights(self.surface.shape[0], self.dy)

    @property
    def wx(self) -> NDArray[np.float64]:
        return trapezoid_weights(self.surface.shape[1], self.dx)

    @property
    def z_geom(self) -> float:
        """z of the height field geom's frame: the nominal top minus the nominal level."""
        return self.z_top - NOMINAL_LEVEL * ELEVATION

    def hfield_values(self) -> NDArray[np.float32]:
        """The surface as MuJoCo's normalised elevation data ``(NROW * NCOL,)``."""
        return hfield_levels(np.ascontiguousarray(self.surface).ravel(), self.z_geom)


@numba.njit(cache=True)
def hfield_level(z: float, z_geom: float) -> float:
    """A surface height ``z`` [m] as MuJoCo's normalised elevation (``np.clip`` to [0, 1] of its
    height above the geom's frame ``z_geom`` [m] over ``ELEVATION``)."""
    u = (z - z_geom) / ELEVATION
    u = u if u > 0.0 else 0.0
    return u if u < 1.0 else 1.0


@numba.njit(cache=True)
def hfield_levels(z: NDArray[np.float64], z_geom: float) -> NDArray[np.float32]:  # pragma: no cover
    """:func:`hfield_level` of every height ``z (n,)`` [m]: ``(n,)`` float32, as MuJoCo keeps it."""
    out = np.empty(z.size, dtype=np.float32)
    for i in range(z.size):
        out[i] = hfield_level(z[i], z_geom)
    return out


def trapezoid_weights(n: int, h: float) -> NDArray[np.float64]:
    """Trapezoid rule weights ``(n,)`` of ``n`` points spaced ``h`` [m]: they sum to ``(n-1) h``."""
    w = np.full(n, h)
    w[0] = w[-1] = h / 2
    return w


def _smooth_profile(
    x: NDArray[np.float64], wavelengths: tuple[float, ...], rng: np.random.Generator
) -> NDArray[np.float64]:
    """A smooth random profile of unit SD: sinusoids of the given wavelengths, random phases."""
    p = np.zeros_like(x)
    for lam in wavelengths:
        p += np.sin(2 * np.pi * x / lam + rng.uniform(0, 2 * np.pi))
    return p / np.sqrt(len(wavelengths) / 2.0)


def make_plank(seed: int, near: float, z_top: float) -> Plank:
    """The plank drawn from ``seed`` (unevenness, twist, density), near end at ``near`` [m],
    nominal top at ``z_top`` [m]."""
    rng = np.random.default_rng([int(seed), 9])  # stream 9: the plank (independent of the run's)
    dx = PLANK_LENGTH / (NCOL - 1)
    dy = PLANK_WIDTH / (NROW - 1)
    s = dx * np.arange(NCOL, dtype=np.float64)  # along the plank from its near end [m]
    y = -PLANK_WIDTH / 2 + dy * np.arange(NROW)
    profile = UNEVEN_SD * _smooth_profile(s, UNEVEN_WAVELENGTHS, rng)
    twist = rng.uniform(-TWIST_MAX, TWIST_MAX)  # total twist over the length [rad]
    slope = twist * (s / PLANK_LENGTH - 0.5)  # cross slope along the length [rad]
    surface = z_top + profile[None, :] + y[:, None] * np.tan(slope)[None, :]
    rho_mean = rng.uniform(*RHO_RANGE)
    rho = rho_mean * (1.0 + RHO_CV * _smooth_profile(s, RHO_WAVELENGTHS, rng))
    return Plank(surface, rho, near, z_top, dx, dy)


@numba.njit(cache=True)
def lower_under_edge(
    surface: NDArray[np.float64],
    rho: NDArray[np.float64],
    wx: NDArray[np.float64],
    wy: NDArray[np.float64],
    c_lo: int,
    c_hi: int,
    z_edge: NDArray[np.float64],
) -> tuple[float, float]:
    """Lower columns ``c_lo..c_hi`` (inclusive) of ``surface (NROW, NCOL)`` [m] to the edge's
    height ``z_edge (NROW,)`` [m] per row (NaN: the edge does not reach that row) where the wood
    stands above it; returns the removed volume [m^3] and mass [kg]. Edits ``surface``."""
    dV = 0.0
    dm = 0.0
    n_col = surface.shape[1]
    for c in range(max(c_lo, 0), min(c_hi, n_col - 1) + 1):
        for r in range(surface.shape[0]):
            z = z_edge[r]
            if np.isnan(z):
                continue
            d = surface[r, c] - z
            if d > 0.0:
                surface[r, c] = z
                v = d * wx[c] * wy[r]
                dV += v
                dm += rho[c] * v
    return dV, dm


def removed_between(
    before: NDArray[np.float64], after: NDArray[np.float64], plank: Plank
) -> tuple[float, float]:
    """Volume [m^3] and mass [kg] of the wood between two surfaces ``(NROW, NCOL)`` (brute
    force over the grid, the check of :func:`lower_under_edge`'s running sums)."""
    d = np.maximum(before - after, 0.0) * plank.wy[:, None] * plank.wx[None, :]
    return float(d.sum()), float((d * plank.rho[None, :]).sum())
