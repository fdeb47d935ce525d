"""F/T sensor processing: MuJoCo's site force/torque -> ``F_ext`` on the tool (world frame).

MuJoCo's ``force``/``torque`` sensors at the ``ft`` site report the wrench the parent (flange
side) exerts on the child subtree (tool side), in the site frame, torque about the site origin.
Newton on the tool subtree gives ``F_parent = m a - m_tool g - F_ext``, so with the tool's
weight known (a tare, as on the real sensor) ``F_ext = -F_parent - m_tool g`` up to the tool's
own inertial force, which the real sensor measures too.
"""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from iakt_cli.robot.lwr4 import ToolSpec

# Noise: the Mini45's resolution with a 16-bit DAQ is of the order 1/16 N and 1/376 Nm
# (SI-290-10 calibration, est.); its accuracy (0.75-1.25 % of range, paper B) is a calibration
# error, not white noise. White noise SD used:
FT_NOISE_FORCE = 0.06  # [N] (est.)
FT_NOISE_TORQUE = 0.003  # [Nm] (est.)


class FTSensor:
    """Reads the simulated sensor and returns ``F_ext`` ``(6,)`` [N, Nm] in the world frame,
    torque about the sensor origin, tool weight removed, noise drawn from ``rng``."""

    def __init__(self, model: mujoco.MjModel, tool: ToolSpec, rng: np.random.Generator | None,
                 noise: bool = True) -> None:
        self.site = model.site("ft").id
        self.adr_f = model.sensor_adr[model.sensor("ft_force").id]
        self.adr_t = model.sensor_adr[model.sensor("ft_torque").id]
        self.g = np.asarray(model.opt.gravity, dtype=np.float64).copy()
        self.m_tool = tool.mass
        self.com_local = np.asarray(tool.com, dtype=np.float64)
        self.rng = rng
        self.noise = noise and rng is not None

    def read(self, data: mujoco.MjData) -> NDArray[np.float64]:
        R = data.site_xmat[self.site].reshape(3, 3)
        f = R @ data.sensordata[self.adr_f:self.adr_f + 3]
        t = R @ data.sensordata[self.adr_t:self.adr_t + 3]
        W = self.m_tool * self.g
        r = R @ self.com_local
        F = np.empty(6)
        F[:3] = -f - W
        F[3:] = -t - np.cross(r, W)
        if self.noise:
            assert self.rng is not None
            F[:3] += self.rng.normal(0.0, FT_NOISE_FORCE, 3)
            F[3:] += self.rng.normal(0.0, FT_NOISE_TORQUE, 3)
        return F

    @staticmethod
    def to_point(F: NDArray[np.float64], p_sensor: NDArray[np.float64],
                 p: NDArray[np.float64]) -> NDArray[np.float64]:
        """The same wrench with its torque taken about point ``p`` (world) instead of the sensor."""
        out = F.copy()
        out[3:] = F[3:] + np.cross(p_sensor - p, F[:3])
        return out
