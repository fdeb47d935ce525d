"""The workcell's MJCF: the arm of :mod:`iakt_cli.robot.lwr4` with a task's additions.

The robot stands at the world origin unless the task places it (:attr:`TaskScene.base`); the task
adds its tool below the F/T sensor, its workpiece and where the hand grasps
(:class:`iakt_cli.tasks.base.TaskScene`).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco

from iakt_cli.robot.lwr4 import (
    RESIDUAL_FRACTION,
    WRIST_GRASP,
    ToolSpec,
    actuators_xml,
    arm_xml,
    sensors_xml,
)
from iakt_cli.tasks.base import TaskScene

TIMESTEP = 0.001  # [s] physics step (MuJoCo notes, PHYSICAL.md)


@dataclass(frozen=True)
class Scene:
    """A compiled workcell: the model, its tool, the grasp and the hand's mass it was built with,
    and the MJCF it was compiled from."""

    model: mujoco.MjModel
    tool: ToolSpec
    grasp: str
    hand_mass: float
    task: str
    xml: str


def scene_xml(
    ts: TaskScene, hand_mass: float, grasp: str, friction_fraction: float = RESIDUAL_FRACTION
) -> str:
    above = WRIST_GRASP if ts.grasp_above is None else ts.grasp_above
    return f"""
<mujoco model="iakt_{ts.name}">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="{TIMESTEP}" integrator="implicitfast" gravity="0 0 -9.81"/>
  <visual><global offwidth="1280" offheight="720"/></visual>
  <default><geom solref="0.005 1"/></default>
  <asset>{ts.asset_xml}</asset>
  <worldbody>
    <light pos="0.5 0 2" dir="0 0 -1"/>
    {ts.worldbody_xml}
    {arm_xml(ts.tool, hand_mass, grasp, above, friction_fraction, ts.base)}
  </worldbody>
  <tendon>{ts.tendon_xml}</tendon>
  <actuator>
    {actuators_xml()}
  </actuator>
  <sensor>
    {sensors_xml()}
  </sensor>
</mujoco>"""


def build_scene(
    ts: TaskScene, hand_mass: float = 1.5, grasp: str = "tool", friction_fraction: float = RESIDUAL_FRACTION
) -> Scene:
    """Compile the workcell of a task. ``hand_mass`` 0 removes the hand's inertia;
    ``friction_fraction``: the joints' residual friction (:func:`iakt_cli.robot.lwr4.residual_friction`,
    validated by the caller's config)."""
    xml = scene_xml(ts, max(hand_mass, 1e-6), grasp, friction_fraction)
    return Scene(mujoco.MjModel.from_xml_string(xml), ts.tool, grasp, hand_mass, ts.name, xml)
