"""``iakt replay``: reenactment of a learned DMP through the Cartesian impedance controller.

The DMP is integrated online, one step per control tick, inside the simulation loop.

- Position: ``x_des`` from the DMP's x, y, z; orientation from its quaternion (renormalized)
  when the model holds one, else the start orientation; ``--fixed-orientation`` keeps the start
  orientation with the rotational stiffness raised to the highest value paper B names.
- Hybrid z (paper B, II-C): when the model's ``f_z`` asks for more than ``FORCE_THRESHOLD``
  the z stiffness is 0 and the controller commands ``f_des = (0, 0, -f_z)`` (``f_z`` is the
  environment's force on the tool as the F/T sensor logged it; the robot pushes the opposite
  way to reproduce it); otherwise z is position-controlled with ``f_des = 0``.
- Coupling (paper B, II-D): the tracking error ``e = |x_des - x|`` slows the phase,
  ``C_c = alpha_x x clip((e - E_SLOW) / (E_STOP - E_SLOW), 0, 1)``: from ``E_SLOW`` on it slows,
  at ``E_STOP`` it stops, and it resumes as the disturbance fades.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from iakt_cli import __version__
from iakt_cli.controller import ControllerConfig
from iakt_cli.dmp import DMP, DMPRunner, rollout
from iakt_cli.dmp_quat import QuatDMP, QuatRunner, rollout_quat
from iakt_cli.errors import UsageError
from iakt_cli.experiments.workcell import (
    LogHook,
    Recorder,
    RobotHook,
    TaskHook,
    controller_for,
    make_workcell,
)
from iakt_cli.logs import McapLog
from iakt_cli.model_file import load_model, load_quat_block
from iakt_cli.recordings import Demo, write_csv, write_demo_mcap
from iakt_cli.robot.ft import FTSensor
from iakt_cli.sim import Hook, Simulation
from iakt_cli.tasks.base import Task
from iakt_cli.tasks.registry import make_task

FORCE_THRESHOLD = 1.0  # [N] the LWR4+ exerts forces to about 1-3 N (paper B): below is "no force"
E_SLOW, E_STOP = 0.005, 0.010  # [m] coupling thresholds (est.)
ROT_STIFFNESS = (400.0, 400.0, 300.0)  # [Nm/rad] paper B: orthogonal, transversal, longitudinal
ROT_STIFFNESS_FIXED = 400.0  # [Nm/rad] the highest rotational stiffness paper B names


class DMPHook(Hook):
    """Steps the DMP each tick and sets the controller's desired pose, stiffness and force."""

    def __init__(
        self,
        dmp: DMP,
        robot: RobotHook,
        dt: float,
        stiffness: float | np.ndarray,
        fixed: bool,
        coupling: bool = True,
        quat: QuatDMP | None = None,
        rot_stiffness: tuple[float, float, float] = ROT_STIFFNESS,
    ) -> None:
        self.dmp, self.robot, self.dt = dmp, robot, dt
        self.runner = DMPRunner(dmp, dt)
        d = list(dmp.dims)
        self.ip = [d.index(c) for c in ("x", "y", "z")]
        self.iq = [d.index(c) for c in ("qw", "qx", "qy", "qz")] if "qw" in d and not fixed else None
        self.ifz = d.index("fz") if "fz" in d else None
        rot = (ROT_STIFFNESS_FIXED,) * 3 if fixed else rot_stiffness
        lin = np.broadcast_to(np.asarray(stiffness, dtype=np.float64), (3,))
        self.k = np.concatenate([lin, rot])
        self.coupling = coupling
        self.C_c = 0.0
        self.y = dmp.y0.copy()
        self.qrun = QuatRunner(quat, dt) if quat is not None and not fixed else None

    def before_step(self, sim: Simulation) -> None:
        ctrl = self.robot.ctrl
        x = sim.data.site_xpos[ctrl.site]
        e = float(np.linalg.norm(ctrl.x_des - x)) if sim.tick > 0 else 0.0
        p = self.dmp.params
        if self.coupling:
            self.C_c = p.alpha_x * self.runner.x * float(np.clip((e - E_SLOW) / (E_STOP - E_SLOW), 0, 1))
        self.y = self.runner.step(self.C_c)
        ctrl.x_des = self.y[self.ip].copy()
        q = None
        if self.qrun is not None:
            s = float(np.clip(1.0 - self.C_c / (p.alpha_x * max(self.runner.x, 1e-300)), 0.0, 1.0))
            q = self.qrun.step(s)
        elif self.iq is not None:
            q = self.y[self.iq] / np.linalg.norm(self.y[self.iq])
        if q is not None:
            R = np.empty(9)
            mujoco.mju_quat2Mat(R, q)
            ctrl.R_des = R.reshape(3, 3)
        k = self.k.copy()
        f = np.zeros(6)
        if self.ifz is not None and abs(self.y[self.ifz]) > FORCE_THRESHOLD:
            k[2] = 0.0
            f[2] = -self.y[self.ifz]
        ctrl.k_override = k
        ctrl.f_des = f


def open_loop(model_path: Path, out: Path, command: str = "iakt replay --open-loop") -> dict[str, Any]:
    dmp, obj = load_model(model_path)
    t, Y, x = rollout(dmp)
    qdmp = load_quat_block(obj, dmp, model_path)
    if qdmp is not None:  # the orientation comes from the quaternion DMP
        _, Q = rollout_quat(qdmp, dmp.dt, float(t[-1]))
        dmp = replace(dmp, dims=(*dmp.dims, "qw", "qx", "qy", "qz"))
        Y = np.hstack([Y, Q[: len(t)]])
    demo = Demo(str(model_path), t, list(dmp.dims) + ["phase"], np.column_stack([Y, x]), {}, "model")
    suffix = out.suffix.lower()
    if suffix == ".csv":
        write_csv(out, demo)
    elif suffix == ".mcap":
        cols = list(dmp.dims)
        P = np.column_stack([Y[:, cols.index(c)] if c in cols else np.zeros(len(t)) for c in "xyz"])
        parts = [P]
        names = ["x", "y", "z"]
        if "qw" in cols:
            parts.append(Y[:, [cols.index(c) for c in ("qw", "qx", "qy", "qz")]])
            names += ["qw", "qx", "qy", "qz"]
        if "fz" in cols:
            parts.append(np.column_stack([np.zeros(len(t)), np.zeros(len(t)), Y[:, cols.index("fz")]]))
            names += ["fx", "fy", "fz"]
        write_demo_mcap(
            out,
            Demo(str(model_path), t, names, np.hstack(parts), {}, "model"),
            {
                "version": __version__,
                "command": command,
                "model": str(model_path),
                "open_loop": "true",
            },
        )
    else:
        raise UsageError(f"--out must end in .csv or .mcap, got {out.name!r}")
    return {"samples": len(t), "duration": float(t[-1]), "out": str(out)}


def replay(
    model_path: Path,
    out: Path,
    stiffness: float = 4000.0,
    fixed_orientation: bool = False,
    rate: float = 1000.0,
    task: str | Task = "square",
    seed: int = 0,
    settle: float = 0.5,
    metadata: dict[str, Any] | None = None,
    command: str = "iakt replay",
) -> dict[str, Any]:
    """Reenact the model on the simulated robot; returns tracking and template statistics.

    ``metadata`` is added to the log's ``iakt`` record (e.g. the teach run it replicates).
    ``task``: a registered task's name or a task instance (e.g. a planing task of a given plank
    seed, whose final state the caller reads)."""
    the_task = make_task(task) if isinstance(task, str) else task  # unknown names: one line
    if not (0 < stiffness <= 5000):
        raise UsageError(f"--stiffness must be in (0, 5000] N/m (the LWR4+'s range), got {stiffness}")
    if not (0 < rate <= 1000) or abs(1000 / rate - round(1000 / rate)) > 1e-9:
        raise UsageError(f"--rate must divide 1000 Hz (physics step 1 ms), got {rate}")
    if out.suffix.lower() != ".mcap":
        raise UsageError(f"--out must end in .mcap for a simulated replay, got {out.name!r}")
    dmp, obj = load_model(model_path)
    for c in ("x", "y", "z"):
        if c not in dmp.dims:
            raise UsageError(f"{model_path}: the model holds no {c!r} dimension; replay needs x, y, z")
    cell = make_workcell(the_task, 0.0, "tool", dmp.y0[[list(dmp.dims).index(c) for c in "xyz"]])
    dt = 1.0 / rate
    q0 = cell.q_start
    ctrl = controller_for(cell, ControllerConfig(mode="impedance", control_period=dt), 0.0)
    rng = np.random.default_rng(seed)
    robot = RobotHook(cell, ctrl, FTSensor(cell.scene.model, cell.scene.tool, rng))
    # the task names its axes in the world frame (planing: the plank along x is longitudinal)
    rot = getattr(the_task, "rot_stiffness", ROT_STIFFNESS)
    dh = DMPHook(
        dmp, robot, dt, stiffness, fixed_orientation, quat=load_quat_block(obj, dmp, model_path), rot_stiffness=rot
    )
    rec = Recorder()
    md = {
        "version": __version__,
        "command": command,
        "mode": "replay",
        **cell.task.metadata(),
        "seed": seed,
        "model": str(model_path),
        "stiffness": stiffness,
        "fixed_orientation": fixed_orientation,
        "control_rate": rate,
        "config": {
            "stiffness": stiffness,
            "fixed_orientation": fixed_orientation,
            "rate": rate,
            "task": the_task.name,
            "seed": seed,
            "model": str(model_path),
        },
    }
    if obj.get("template"):
        md["template"] = obj["template"]
    md.update(metadata or {})
    log = McapLog(out, md, extra_topics=cell.task.extra_topics)
    lh = LogHook(cell, log, robot, None, "replay", 50.0, rec)
    dims = "[" + ",".join(f'"{c}"' for c in dmp.dims) + "]"
    lh.extra = lambda sim, lg: lg.dmp(sim.t_ns, dh.runner.x, dh.y, dims, dh.C_c)
    track: list[float] = []
    lh2 = _TrackHook(robot, track)
    sim = Simulation(cell.scene.model, dt, [TaskHook(cell.task, rng), dh, robot, lh, lh2])
    sim.reset(q0)
    # run until the DMP's own clock has covered tau (a held phase delays the end), plus the
    # settle time; at most 3 tau in all
    done_at: list[float] = []

    def finished(s: Simulation) -> bool:
        if not done_at and dh.runner.t_phase >= dmp.tau:
            done_at.append(s.t)
        return bool(done_at) and s.t >= done_at[0] + settle

    try:
        sim.run(3.0 * dmp.tau + settle, until=finished)
    except BaseException as exc:
        log.close(False, f"{exc.__class__.__name__}: {exc}", sim.t)
        raise
    path = log.close(True)
    contact = np.array(rec.contact, dtype=bool)
    tr = np.array(track)
    return {
        "out": str(path),
        "duration": float(rec.t[-1]),
        "tracking_rmse_mm": float(np.sqrt(np.mean(tr**2)) * 1e3),
        "tracking_max_mm": float(tr.max() * 1e3),
        **cell.task.metrics(np.array(rec.t), np.array(rec.tip), np.array(rec.working, dtype=bool)),
        "contact_fraction": float(contact.mean()),
    }


class _TrackHook(Hook):
    def __init__(self, robot: RobotHook, out: list[float]) -> None:
        self.robot, self.out = robot, out

    def after_step(self, sim: Simulation) -> None:
        c = self.robot.ctrl
        self.out.append(float(np.linalg.norm(c.x_des - sim.data.site_xpos[c.site])))
