"""The task layer: a task defined outside the package runs through ``teach`` unchanged, and
the square task's nib is the spring-damper its parameters describe."""

from __future__ import annotations

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from iakt_cli.config import load_teach_config
from iakt_cli.human.plans import stroke_plan
from iakt_cli.procedures.teach import prepare_teach, run_teach
from iakt_cli.tasks.base import Task, TaskScene
from iakt_cli.tasks.square import B_NIB, K_NIB, K_STOP, MU_TIP, NIB_TRAVEL, V_STICK, marker_tool, nib_force


class LineTask(Task):
    """A toy task: draw a 6 cm straight line in the air (no workpiece), defined in this file."""

    name = "line"

    def scene(self) -> TaskScene:
        return TaskScene("line", marker_tool())

    def start_pose(self):
        return np.array([0.55, 0.03, 0.10]), np.diag([-1.0, 1.0, -1.0])

    def plan(self, human, rng):
        a = self.start_pose()[0]
        knots = np.array([a, a + [0.0, -0.06, 0.0]])
        return stroke_plan(knots, np.array([1.0]), 0.2)

    def after_step(self, sim):
        y = float(sim.data.site_xpos[self._tcp][1])
        self.state.working = True
        self.state.values = {"y": y}

    def bind(self, model):
        self._tcp = model.site("tcp").id

    def metrics(self, t, tip, working):
        return {"end_y": float(tip[-1, 1]), "samples": int(len(t))}


def test_a_task_defined_outside_the_package_runs_through_teach(tmp_path):
    cfg = load_teach_config(None, {"mode": "vtd", "demos": 1, "seed": 3})
    ses = prepare_teach(cfg, task=LineTask())
    s = run_teach(cfg, tmp_path, command="test", session=ses)
    row = s.demos[0].row()
    # the hand moved the tool along the line: it ends near the line's end, 6 cm away
    assert row["metrics"]["end_y"] == pytest.approx(0.03 - 0.06, abs=0.01)
    with open(tmp_path / "demo_01.mcap", "rb") as fh:
        r = make_reader(fh)
        md = {m.name: m.metadata for m in r.iter_metadata()}
        states = [json.loads(m.data) for _s, _c, m in r.iter_messages(topics=["/task/state"])]
    assert md["iakt"]["task"] == "line"
    # the task's own log: its value is the logged tip's y at the end of the task's interval
    ys = np.array([st["extra"]["y"] for st in states])
    n = row["metrics"]["samples"]
    assert len(ys) > n  # the log also holds the settle time after the task's interval
    assert ys[n - 1] == pytest.approx(row["metrics"]["end_y"], abs=1e-6)


def test_nib_force_is_the_spring_damper_of_its_parameters():
    # below the travel: Hooke plus damping along the normal; Coulomb against the sliding
    c, cd, v = 0.0006, 0.01, np.array([0.05, 0.0])
    nf = nib_force(c, cd, v)
    assert nf.normal == pytest.approx(K_NIB * c + B_NIB * cd, rel=1e-12)
    np.testing.assert_allclose(nf.tangential, [-MU_TIP * nf.normal, 0.0], rtol=1e-12)
    # below V_STICK friction falls linearly with the speed
    slow = nib_force(c, 0.0, np.array([0.0, V_STICK / 4]))
    np.testing.assert_allclose(slow.tangential, [0.0, -MU_TIP * K_NIB * c / 4], rtol=1e-12)
    # past the travel the holder's stop adds its stiffness
    deep = nib_force(NIB_TRAVEL + 1e-4, 0.0, np.zeros(2))
    assert deep.normal == pytest.approx(K_NIB * (NIB_TRAVEL + 1e-4) + K_STOP * 1e-4, rel=1e-12)
    # off the paper, or pulled away faster than the nib relaxes: no force (it cannot pull)
    assert nib_force(-1e-4, 0.0, v).normal == 0.0
    assert nib_force(1e-5, -1.0, v).normal == 0.0


def test_static_press_compresses_the_nib_by_force_over_stiffness(tmp_path):
    """A steady 2 N press in gravity compensation: the nib carries the press (and the tool's
    weight is compensated), so its compression is F / K_NIB."""
    from iakt_cli.controller import ControllerConfig
    from iakt_cli.procedures.workcell import RobotHook, TaskHook, controller_for, make_workcell
    from iakt_cli.robot.ft import FTSensor
    from iakt_cli.sim import Hook, Simulation
    from iakt_cli.tasks.square import SquareTask

    task = SquareTask()
    cell = make_workcell(task, 0.0, "tool")
    cell.scene.model.dof_frictionloss[:] = 0.0
    ctrl = controller_for(cell, ControllerConfig(mode="gravity"), 0.0)
    robot = RobotHook(cell, ctrl, FTSensor(cell.scene.model, cell.scene.tool, None, noise=False))

    class Press(Hook):
        def before_step(self, sim):
            sim.data.xfrc_applied[cell.scene.model.body("tool").id, :3] = [0.0, 0.0, -2.0]

    sim = Simulation(cell.scene.model, 0.001, [TaskHook(task, np.random.default_rng(0)), Press(), robot])
    sim.reset(cell.q_start)
    sim.run(3.0)
    assert task.state.values["nib_force"] == pytest.approx(2.0, rel=0.03)
    assert task.state.values["nib_compression"] == pytest.approx(2.0 / K_NIB, rel=0.03)
    assert task.state.working
