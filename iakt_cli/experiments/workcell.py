"""The square-task workcell at run time: scene, start posture, and the simulation hooks that
connect controller, F/T sensor, simulated hand and log."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from iakt_cli.controller import CartesianImpedance, ControllerConfig
from iakt_cli.human.hand import SimulatedHand
from iakt_cli.logs import McapLog
from iakt_cli.robot.ft import FTSensor
from iakt_cli.robot.kinematics import operational_inertia, site_jacobian, solve_ik
from iakt_cli.robot.scene import Scene, build_square_scene
from iakt_cli.sim import Hook, Simulation

# Tool pointing down (flange z along world -z), tool x along world -x: a rotation of pi about y,
# reachable without running into J7's +-170 deg limit.
R_TOOL_DOWN = np.diag([-1.0, 1.0, -1.0])
Q_SEED = np.array([0.0, -0.35, 0.0, 1.4, 0.0, -1.4, 0.0])  # elbow up, in front of the base
START_PENETRATION = 0.0  # [m] the tip is placed on the paper, just touching it
JOINT_NAMES = '["j1","j2","j3","j4","j5","j6","j7"]'
TF_BODIES = ("link1", "link2", "link3", "link4", "link5", "link6", "link7", "tool")


@dataclass
class Workcell:
    scene: Scene
    tcp: int
    hand_body: int
    q_start: NDArray[np.float64]
    apparent_mass: float  # mean translational apparent mass in x, y at the start [kg]

    def surface_point(self, xy: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([xy[0], xy[1], self.scene.paper_z + self.scene.tip_radius - START_PENETRATION])

    def ik(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        return solve_ik(self.scene.model, self.tcp, x, R_TOOL_DOWN, Q_SEED)


def make_workcell(hand_mass: float, grasp: str, start_xy: NDArray[np.float64] | None = None) -> Workcell:
    scene = build_square_scene(hand_mass=hand_mass, grasp=grasp)
    m = scene.model
    tcp = m.site("tcp").id
    hand = m.body("hand").id
    xy = scene.template[0, :2] if start_xy is None else start_xy
    x0 = np.array([xy[0], xy[1], scene.paper_z + scene.tip_radius - START_PENETRATION])
    q0 = solve_ik(m, tcp, x0, R_TOOL_DOWN, Q_SEED)
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    J = site_jacobian(m, d, tcp)
    lam = operational_inertia(m, d, J)
    return Workcell(scene, tcp, hand, q0, float(np.mean(np.diag(lam)[:2])))


def mat2quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).reshape(-1))
    return q


@dataclass
class Recorder:
    """Arrays kept in memory for the demo's statistics (the MCAP log holds everything)."""

    t: list[float] = field(default_factory=list)
    tip: list[NDArray[np.float64]] = field(default_factory=list)
    contact: list[bool] = field(default_factory=list)
    hand: list[NDArray[np.float64]] = field(default_factory=list)
    f_ext: list[NDArray[np.float64]] = field(default_factory=list)


class RobotHook(Hook):
    """F/T reading -> controller -> joint torques, every control tick."""

    def __init__(self, cell: Workcell, ctrl: CartesianImpedance, ft: FTSensor) -> None:
        self.cell, self.ctrl, self.ft = cell, ctrl, ft
        self.F_ext = np.zeros(6)  # world frame, torque about the sensor origin
        self.tau = np.zeros(7)

    def initialize(self, sim: Simulation) -> None:
        self.ctrl.initialize(sim.data)

    def before_step(self, sim: Simulation) -> None:
        d = sim.data
        self.F_ext = self.ft.read(d)
        F_tcp = FTSensor.to_point(self.F_ext, d.site_xpos[self.ft.site], d.site_xpos[self.cell.tcp])
        self.tau = self.ctrl.compute(d, F_tcp)
        d.ctrl[:] = self.tau


class HandHook(Hook):
    """The simulated hand's force on the grasp point (and the support of its own weight)."""

    def __init__(self, cell: Workcell, hand: SimulatedHand, hand_mass: float) -> None:
        self.cell, self.hand = cell, hand
        self.support = -hand_mass * np.asarray(cell.scene.model.opt.gravity)
        self.F = np.zeros(3)
        self._v_prev = np.zeros(3)
        self._Jp = np.zeros((3, cell.scene.model.nv))
        self.active = True
        self.guide: Any = None  # a controller whose x_des a following hand goes with

    def initialize(self, sim: Simulation) -> None:
        self._v_prev[:] = 0.0

    def before_step(self, sim: Simulation) -> None:
        d = sim.data
        mujoco.mj_jacSite(sim.model, d, self._Jp, None, self.cell.tcp)
        v = self._Jp @ d.qvel
        a = (v - self._v_prev) / sim.control_period
        self._v_prev = v
        guide = None if self.guide is None else self.guide.x_des
        self.F = (
            self.hand.force(sim.t, d.site_xpos[self.cell.tcp], v, a, guide) if self.active else np.zeros(3)
        )
        d.xfrc_applied[self.cell.hand_body, :3] = self.F + self.support


class LogHook(Hook):
    """Writes the topic contract every control tick, /tf decimated."""

    def __init__(
        self,
        cell: Workcell,
        log: McapLog | None,
        robot: RobotHook,
        handhook: HandHook | None,
        mode: str,
        tf_rate: float,
        rec: Recorder,
    ) -> None:
        self.cell, self.log, self.robot, self.hh = cell, log, robot, handhook
        self.mode = mode
        self.tf_every = 1
        self.tf_rate = tf_rate
        self.rec = rec
        m = cell.scene.model
        self.tf_ids = [m.body(b).id for b in TF_BODIES]
        self.extra: Any = None  # optional callable(sim, log) for additional topics
        self._hw = np.zeros(6)
        self.tool_body = m.body("tool").id

    def initialize(self, sim: Simulation) -> None:
        self.tf_every = max(1, int(round(1.0 / (self.tf_rate * sim.control_period))))

    def after_step(self, sim: Simulation) -> None:
        d = sim.data
        tcp = self.cell.tcp
        x = d.site_xpos[tcp].copy()
        ctrl = self.robot.ctrl
        st = ctrl.state
        hand_F = self.hh.F if self.hh is not None else np.zeros(3)
        self.rec.t.append(sim.t)
        self.rec.tip.append(x)
        self.rec.contact.append(st.contact)
        self.rec.hand.append(hand_F.copy())
        self.rec.f_ext.append(self.robot.F_ext.copy())
        log = self.log
        if log is None:
            return
        tn = sim.t_ns
        q_tool = d.xquat[self.tool_body]  # the TCP site carries the tool body's orientation
        log.pose("/tcp/pose", tn, x, q_tool)
        xd = ctrl.x_des if ctrl.cfg.mode == "impedance" else x
        log.pose("/tcp/desired", tn, xd, mat2quat(ctrl.R_des))
        log.wrench("/ft/wrench", tn, self.robot.F_ext)
        self._hw[:3] = hand_F
        log.wrench("/human/wrench", tn, self._hw)
        log.joints(tn, JOINT_NAMES, d.qpos, d.qvel, self.robot.tau)
        log.controller(tn, self.mode, st.stiffness, st.damping, st.f_fwd, st.contact)
        if self.extra is not None:
            self.extra(sim, log)
        if sim.tick % self.tf_every == 0:
            frames = [("world", TF_BODIES[i], d.xpos[b], d.xquat[b]) for i, b in enumerate(self.tf_ids)]
            log.tf(tn, frames)


def controller_for(cell: Workcell, cfg: ControllerConfig, hand_mass: float) -> CartesianImpedance:
    return CartesianImpedance(
        cell.scene.model,
        cfg,
        cell.tcp,
        cell.scene.paper_z,
        cell.scene.tip_radius,
        hand_body=cell.hand_body,
        hand_mass=hand_mass,
    )
