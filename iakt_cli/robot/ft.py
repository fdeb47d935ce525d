"""F/T sensor processing: MuJoCo's site force/torque -> ``F_ext`` on the tool (world frame).

MuJoCo's ``force``/``torque`` sensors at the ``ft`` site report the wrench the parent (flange
side) exerts on the child subtree (tool side), in the site frame, torque about the site origin.
Newton on the tool subtree gives ``F_parent = m a - m_tool g - F_ext``, so with the tool's
weight known (a tare, as on the real sensor) ``F_ext = -F_parent - m_tool g`` up to the tool's
own inertial force, which the real sensor measures too.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numba
import numpy as np
from numpy.typing import NDArray

from iakt_cli.robot.lwr4 import ToolSpec

# Noise: the Mini45's resolution with a 16-bit DAQ is of the order 1/16 N and 1/376 Nm
# (SI-290-10 calibration, est.); its accuracy (0.75-1.25 % of range, paper B) is a calibration
# error, not white noise. White noise SD used:
FT_NOISE_FORCE = 0.06  # [N] (est.)
FT_NOISE_TORQUE = 0.003  # [Nm] (est.)


@numba.njit(cache=True)
def wrench_from_reading(
    R: NDArray[np.float64],
    f_site: NDArray[np.float64],
    t_site: NDArray[np.float64],
    m_tool: float,
    g: NDArray[np.float64],
    com_local: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``F_ext (6,)`` world frame from the site-frame reading: ``-R f - m g``,
    ``-R t - (R c) x m g`` (torque about the sensor origin)."""
    W = m_tool * g
    r = R @ com_local
    F = np.empty(6)
    F[:3] = -(R @ f_site) - W
    F[3:] = -(R @ t_site) - np.cross(r, W)
    return F


@numba.njit(cache=True)
def shift_wrench(
    F: NDArray[np.float64], p_from: NDArray[np.float64], p_to: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The same wrench with its torque taken about ``p_to`` instead of ``p_from`` (world)."""
    out = F.copy()
    out[3:] = F[3:] + np.cross(p_from - p_to, F[:3])
    return out


@numba.njit(cache=True)
def _read_kernel(
    sensordata: NDArray[np.float64],
    adr_f: int,
    adr_t: int,
    xmat: NDArray[np.float64],
    m_tool: float,
    g: NDArray[np.float64],
    com_local: NDArray[np.float64],
    sd: NDArray[np.float64],
    xi: NDArray[np.float64],
    noise: bool,
    p_from: NDArray[np.float64],
    p_to: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:  # pragma: no cover
    """``F_ext (6,)`` (:func:`wrench_from_reading` of the force and torque readings at
    ``sensordata[adr_f:]``, ``[adr_t:]`` and the site's rotation ``xmat (9,)``, plus ``sd * xi``
    with ``noise``) and the same wrench about ``p_to`` (:func:`shift_wrench`)."""
    F = wrench_from_reading(
        xmat.reshape(3, 3), sensordata[adr_f : adr_f + 3], sensordata[adr_t : adr_t + 3], m_tool, g,
        com_local,
    )  # fmt: skip
    if noise:
        F += sd * xi
    return F, shift_wrench(F, p_from, p_to)


class FTSensor:
    """Reads the simulated sensor and returns ``F_ext`` ``(6,)`` [N, Nm] in the world frame,
    torque about the sensor origin, tool weight removed, noise drawn from ``rng``."""

    def __init__(
        self,
        model: mujoco.MjModel,
        tool: ToolSpec,
        rng: np.random.Generator | None,
        noise: bool = True,
    ) -> None:
        self.site = model.site("ft").id
        self.adr_f = model.sensor_adr[model.sensor("ft_force").id]
        self.adr_t = model.sensor_adr[model.sensor("ft_torque").id]
        self.g = np.asarray(model.opt.gravity, dtype=np.float64).copy()
        self.m_tool = tool.mass
        self.com_local = np.asarray(tool.com, dtype=np.float64)
        self.rng = rng
        self.noise = noise and rng is not None
        self._sd = np.array([FT_NOISE_FORCE] * 3 + [FT_NOISE_TORQUE] * 3)
        # the data last read and its sensor, rotation and position views
        self._views: tuple[mujoco.MjData, NDArray[Any], NDArray[Any], NDArray[Any]] | None = None

    def read(self, data: mujoco.MjData) -> NDArray[np.float64]:
        return self.read_at(data, data.site_xpos[self.site])[0]

    def read_at(
        self, data: mujoco.MjData, p: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``F_ext (6,)`` as :meth:`read`, and the same wrench with its torque about ``p (3,)``
        [m] (world), in one compiled call."""
        v = self._views
        if v is None or v[0] is not data:
            v = self._views = (data, data.sensordata, data.site_xmat[self.site], data.site_xpos[self.site])
        xi = self.rng.standard_normal(6) if self.noise and self.rng is not None else self._sd
        return _read_kernel(
            v[1], self.adr_f, self.adr_t, v[2], self.m_tool, self.g, self.com_local, self._sd, xi,
            self.noise, v[3], p,
        )  # fmt: skip
