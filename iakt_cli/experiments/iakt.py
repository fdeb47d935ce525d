"""``iakt teach --mode iakt`` (paper A's procedure) and ``--mode gravity --learn`` (its case A).

IAKT: demonstration 1 in gravity compensation with VTD; each further demonstration starts at the
same point while the robot reenacts the current DMP with the stiffness of the schedule and the
simulated human holds the tool, follows the robot's progress and corrects it; after every
demonstration the last three are crosswarped and the DMP is learned again from them. Finally the
robot replicates the task on its own at 4000 N/m in all directions.

Choices where paper A is silent (documented in the README): assisted demonstrations run the
impedance controller without VTD and without the phase coupling (the human's corrections are
meant to move the robot, not to stop it); the DMP models x, y, z (the orientation stays locked).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.config import TeachConfig
from iakt_cli.controller import ControllerConfig
from iakt_cli.dmp import DMP, DMPParams, fit_dmp
from iakt_cli.dtw import crosswarp
from iakt_cli.experiments.replay import DMPHook, replay
from iakt_cli.experiments.teach import (
    DemoStats,
    TeachSession,
    demo_metadata,
    prepare_teach,
    run_demo,
    summary_header,
)
from iakt_cli.experiments.workcell import Recorder, RobotHook
from iakt_cli.human.hand import SimulatedHand
from iakt_cli.logs import write_json_atomic
from iakt_cli.model_file import save_model
from iakt_cli.sim import Hook, Simulation

K_BASE = 100.0  # [N/m] k_c = 2^(i-1) * 100 N/m (paper A, V)
K_Z_HOLD = 2000.0  # [N/m] z held here until k_c reaches it (paper A)
K_REPLICATION = 4000.0  # [N/m] final reproduction in all directions (paper A)
RETAIN = 3  # the last three demonstrations feed the model (paper A)
DIMS = ("x", "y", "z")


def stiffness_schedule(n_demos: int, schedule: tuple[float, ...] | None) -> list[np.ndarray]:
    """Translational stiffness ``(3,)`` [N/m] of demonstrations 2..N (paper A, V).

    ``k = 2^(i-1) 100`` in x and y; z stays at 2000 N/m until k reaches 2000, then all axes equal.
    """
    ks = list(schedule) if schedule is not None else [2.0 ** (i - 1) * K_BASE for i in range(2, n_demos + 1)]
    return [np.array([k, k, max(k, K_Z_HOLD)]) for k in ks]


class AssistHook(Hook):
    """Runs the current DMP on the robot during an assisted demonstration (bound per demo)."""

    first = True

    def __init__(self, dmp: DMP, dt: float, k_lin: np.ndarray) -> None:
        self.dmp, self.dt, self.k_lin = dmp, dt, k_lin
        self.inner: DMPHook | None = None

    def bind(self, robot: RobotHook) -> None:
        self.inner = DMPHook(self.dmp, robot, self.dt, self.k_lin, fixed=False, coupling=False)

    def before_step(self, sim: Simulation) -> None:
        assert self.inner is not None
        self.inner.before_step(sim)


MAX_STRETCH = 2.0  # an assisted demonstration may take up to twice the primitive's duration


def _finished_when_drawn(
    hand: SimulatedHand, tcp: int, tau: float, settle: float, done_at: list[float]
) -> Callable[[Simulation], bool]:
    """``until`` for an assisted demonstration: records when the task was drawn, then lets the
    hold of ``settle`` seconds follow."""

    def until(sim: Simulation) -> bool:
        if not done_at and sim.t >= tau and hand.at_end(sim.data.site_xpos[tcp]):
            done_at.append(sim.t)
        return bool(done_at) and sim.t >= done_at[0] + settle

    return until


def learn_from(tips: list[np.ndarray], dt: float, retain: int | None = RETAIN) -> tuple[DMP, bool]:
    """DMP from the last ``retain`` demonstrations' tip paths ``(n_k, 3)`` [m] (all of them with
    ``None``), crosswarped onto the last one."""
    use = tips if retain is None else tips[-retain:]
    aligned = len(use) >= 2
    arrays = crosswarp(use, -1).aligned if aligned else use
    return fit_dmp(arrays, dt, DMPParams(), DIMS), aligned


def run_iakt(
    cfg: TeachConfig,
    out_dir: Path,
    argv: list[str] | None = None,
    progress: Callable[[int, float, float], None] | None = None,
    on_demo: Callable[[DemoStats], None] | None = None,
    session: TeachSession | None = None,
) -> dict[str, Any]:
    """The IAKT procedure (``cfg.mode == 'iakt'``) or batch learning after gravity/VTD demos
    (``cfg.learn``); writes demo logs, intermediate models, the replication log and a summary."""
    argv = list(sys.argv) if argv is None else argv
    ses = prepare_teach(cfg) if session is None else session
    human, cell = ses.human, ses.cell
    dt = 1.0 / cfg.sim.control_rate
    rng = np.random.default_rng(cfg.seed)
    hand = SimulatedHand(human, rng, cell.apparent_mass, dt)
    schedule = stiffness_schedule(cfg.demos, cfg.schedule) if cfg.mode == "iakt" else []
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    summary = summary_header(cfg, ses, rows)
    summary.update({"models": [], "replication": None})
    tips: list[np.ndarray] = []
    logs: list[str] = []
    dmp: DMP | None = None
    z_surf = cell.surface_point(cell.scene.template[0, :2])[2]
    try:
        for i in range(1, cfg.demos + 1):
            plan = hand.new_square(cell.scene.template, z_surf)
            assisted = cfg.mode == "iakt" and i >= 2
            hand.follow = assisted
            extra: list[Hook] = []
            duration = None
            until = None
            done_at: list[float] = []
            if assisted:
                assert dmp is not None
                k_lin = schedule[i - 2]
                ctrl_cfg = ControllerConfig(mode="impedance", control_period=dt)
                extra = [AssistHook(dmp, dt, k_lin)]
                # the demonstration lasts until the person has drawn the square back to the end
                # point and the primitive has run its course (at most MAX_STRETCH x its tau)
                duration = MAX_STRETCH * dmp.tau
                until = _finished_when_drawn(hand, cell.tcp, dmp.tau, cfg.sim.settle_time, done_at)
                stiff = k_lin.tolist()
            else:
                mode = "vtd" if cfg.mode == "iakt" else cfg.mode
                ctrl_cfg = ControllerConfig(mode=mode, control_period=dt)
                stiff = [0.0, 0.0, 0.0]
            md = demo_metadata(cfg, human, cell, i, argv, {"assisted": assisted, "stiffness": stiff})
            rec = Recorder()
            total = (duration or plan.duration) + cfg.sim.settle_time
            tick = (lambda t, i=i, total=total: progress(i, t, total)) if progress else None
            st, path = run_demo(
                cell,
                hand,
                ctrl_cfg,
                plan,
                out_dir / f"demo_{i:02d}.mcap",
                md,
                cfg,
                rng,
                i,
                tick,
                extra,
                duration,
                rec,
                until,
            )
            st.stiffness = stiff
            if assisted:
                st.felt_mass = None  # the person did not drive the tool
            row = st.row()
            row["assisted"] = assisted
            rows.append(row)
            # the demonstration is what was drawn until its end, not the hold that follows
            end = done_at[0] if done_at else (duration or plan.duration)
            row["task_drawn"] = bool(done_at) if assisted else True
            n_demo = int(round(end / dt)) + 1
            tips.append(np.array(rec.tip[:n_demo]))
            logs.append(str(path))
            if cfg.mode == "iakt" and i < cfg.demos:
                dmp, aligned = learn_from(tips, dt)
                mpath = out_dir / f"model_after_{i:02d}.json"
                save_model(mpath, dmp, logs[-RETAIN:], aligned, {"template": cell.scene.template.tolist()})
                summary["models"].append(str(mpath))
            if on_demo is not None:
                on_demo(st)
            write_json_atomic(out_dir / "summary.json", summary)
        if cfg.mode == "iakt":
            dmp, aligned = learn_from(tips, dt)
            sources = logs[-RETAIN:]
        else:
            dmp, aligned = learn_from(tips, dt, retain=None)  # batch: all N demonstrations
            sources = logs
        final = out_dir / "model_final.json"
        save_model(final, dmp, sources, aligned, {"template": cell.scene.template.tolist()})
        summary["models"].append(str(final))
        rep = replay(
            final,
            out_dir / "replication.mcap",
            stiffness=K_REPLICATION,
            rate=cfg.sim.control_rate,
            seed=cfg.seed,
            metadata={"teach_config": cfg.to_dict(), "demonstrator": human.to_dict()},
        )
        summary["replication"] = rep
        summary["status"] = "complete"
    except BaseException as exc:
        summary["status"] = f"stopped: {exc.__class__.__name__}: {exc}"
        write_json_atomic(out_dir / "summary.json", summary)
        raise
    write_json_atomic(out_dir / "summary.json", summary)
    return summary
