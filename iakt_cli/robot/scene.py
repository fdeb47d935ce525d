"""Workcell scenes built from the arm of :mod:`iakt_cli.robot.lwr4`.

The square task (paper A): the robot stands on a table (base at the world origin, table top at
z = 0); an A4 sheet lies on the table; four points 10 cm apart mark the square's corners.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from iakt_cli.robot.lwr4 import (
    TIP_SOLIMP,
    TIP_SOLREF,
    ToolSpec,
    actuators_xml,
    arm_xml,
    marker_tool,
    sensors_xml,
)

TIMESTEP = 0.001  # [s] physics step (MuJoCo notes, PHYSICAL.md)
PAPER_THICKNESS = 0.0002  # [m] 80 g/m^2 office paper is ~0.1 mm; 0.2 mm keeps the geom resolvable
SQUARE_SIDE = 0.10  # [m] four points 10 cm apart (paper A)
SQUARE_CENTRE = (0.55, 0.0)  # [m] in front of the robot at a comfortable reach (est.)
# Felt marker tip on paper: no primary source; 0.3 sits in the range for polymer on paper (est.).
TIP_PAPER_FRICTION = 0.3


@dataclass(frozen=True)
class Scene:
    """A compiled workcell and the facts about it that controllers and humans need."""

    model: mujoco.MjModel
    tool: ToolSpec
    grasp: str
    paper_z: float  # top surface of the paper [m]
    tip_radius: float  # [m]
    template: np.ndarray  # (4, 3) corner points of the square, world frame [m], clockwise from UR
    hand_mass: float


def square_template(
    centre: tuple[float, float] = SQUARE_CENTRE,
    side: float = SQUARE_SIDE,
    z: float = PAPER_THICKNESS,
) -> np.ndarray:
    """Corners ``(4, 3)`` [m], clockwise seen from above, starting at the upper-right point.

    The sheet's "up" is +x (away from the robot base), "right" is -y.
    """
    cx, cy = centre
    h = side / 2
    return np.array(
        [
            [cx + h, cy - h, z],  # upper right (start and end)
            [cx - h, cy - h, z],  # lower right
            [cx - h, cy + h, z],  # lower left
            [cx + h, cy + h, z],  # upper left
        ]
    )


def square_scene_xml(
    tool: ToolSpec,
    hand_mass: float,
    grasp: str,
    template: np.ndarray,
    control_timestep: float = TIMESTEP,
) -> str:
    dots = "\n".join(
        f'<site name="point{k + 1}" pos="{p[0]} {p[1]} {PAPER_THICKNESS}" size="0.003" '
        f'type="cylinder" rgba="0 0 0 1"/>'
        for k, p in enumerate(template)
    )
    cx, cy = template[:, 0].mean(), template[:, 1].mean()
    return f"""
<mujoco model="iakt_square">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <default><geom solref="0.005 1"/></default>
  <worldbody>
    <light pos="0.5 0 2" dir="0 0 -1"/>
    <geom name="table" type="box" pos="0.4 0 -0.02" size="0.6 0.6 0.02" rgba="0.55 0.4 0.25 1"
          contype="0" conaffinity="1"/>
    <geom name="paper" type="box" pos="{cx} {cy} {PAPER_THICKNESS / 2}"
          size="0.1485 0.105 {PAPER_THICKNESS / 2}" rgba="1 1 1 1" contype="0" conaffinity="1"
          friction="{TIP_PAPER_FRICTION} 0.005 0.0001" solref="{TIP_SOLREF[0]} {TIP_SOLREF[1]}"
          solimp="{TIP_SOLIMP[0]} {TIP_SOLIMP[1]} {TIP_SOLIMP[2]}"/>
    {dots}
    {arm_xml(tool, hand_mass, grasp)}
  </worldbody>
  <actuator>
    {actuators_xml()}
  </actuator>
  <sensor>
    {sensors_xml()}
  </sensor>
</mujoco>"""


def build_square_scene(hand_mass: float = 1.5, grasp: str = "tool") -> Scene:
    """Compile the square-drawing workcell. ``hand_mass`` 0 removes the hand's inertia."""
    tool = marker_tool()
    template = square_template()
    xml = square_scene_xml(tool, max(hand_mass, 1e-6), grasp, template)
    model = mujoco.MjModel.from_xml_string(xml)
    return Scene(model, tool, grasp, PAPER_THICKNESS, 0.002, template, hand_mass)
