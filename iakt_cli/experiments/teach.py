"""``iakt teach``: demonstrations by the simulated human through the simulated robot."""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli import __version__
from iakt_cli.config import TeachConfig
from iakt_cli.controller import ControllerConfig
from iakt_cli.errors import IaktError, SimulationFault, UsageError
from iakt_cli.experiments.workcell import (
    HandHook,
    LogHook,
    Recorder,
    RobotHook,
    Workcell,
    controller_for,
    make_workcell,
)
from iakt_cli.human.hand import SimulatedHand
from iakt_cli.human.plans import Plan, read_path_csv, recorded_plan
from iakt_cli.human.profiles import HumanParams, demonstrator
from iakt_cli.logs import McapLog, write_json_atomic
from iakt_cli.metrics import template_distance
from iakt_cli.robot.ft import FTSensor
from iakt_cli.robot.scene import SQUARE_CENTRE
from iakt_cli.sim import Simulation

PAPER_HALF = (0.1485, 0.105)  # [m] A4 sheet half sizes (scene.py)
PATH_Z_TOL = 0.005  # [m] a recorded path must stay this close to the paper surface


@dataclass
class DemoStats:
    index: int
    path: str
    complete: bool
    duration: float  # [s]
    template_mean_mm: float
    template_max_mm: float
    contact_fraction: float
    human_force_peak: float  # [N] norm of the hand force
    human_force_mean: float
    human_work: float  # [J] net mechanical work of the hand on the tool
    human_work_positive: float  # [J]
    felt_mass: float | None  # [kg] the inertia the hand felt (internal-model input)
    stiffness: list[float] | None = None  # [N/m] commanded translational stiffness (assisted)

    def row(self) -> dict[str, Any]:
        return dict(self.__dict__)


def stats_from(
    rec: Recorder,
    template: np.ndarray,
    hand: SimulatedHand,
    felt: float,
    index: int,
    path: str,
    complete: bool,
) -> DemoStats:
    tip = np.array(rec.tip) if rec.tip else np.zeros((0, 3))
    contact = np.array(rec.contact, dtype=bool)
    F = np.array(rec.hand) if rec.hand else np.zeros((0, 3))
    td = template_distance(tip[contact], template) if contact.any() else {"mean": np.nan, "max": np.nan}
    Fn = np.linalg.norm(F, axis=1) if len(F) else np.zeros(1)
    return DemoStats(
        index,
        path,
        complete,
        rec.t[-1] if rec.t else 0.0,
        td["mean"],
        td["max"],
        float(contact.mean()) if contact.size else 0.0,
        float(Fn.max()),
        float(Fn.mean()),
        hand.work,
        hand.work_positive,
        felt,
    )


def _check_on_paper(A: np.ndarray, source: str) -> None:
    cx, cy = SQUARE_CENTRE
    off = np.abs(A[:, 1:3] - [cx, cy]) > PAPER_HALF
    if off.any():
        i = int(np.argwhere(off)[0, 0])
        raise UsageError(
            f"{source}: point {i + 1} {A[i, 1:4].round(4).tolist()} is outside the "
            "workspace (off the paper sheet)"
        )


def validate_path(cell: Workcell, A: np.ndarray, source: str) -> None:
    """A recorded path must lie on the paper sheet and be reachable with the tool down."""
    sc = cell.scene
    _check_on_paper(A, source)
    dz = np.abs(A[:, 3] - (sc.paper_z + sc.tip_radius))
    if dz.max() > PATH_Z_TOL:
        i = int(np.argmax(dz))
        raise UsageError(
            f"{source}: point {i + 1} is {dz[i] * 1e3:.1f} mm off the paper surface "
            f"(z = {sc.paper_z + sc.tip_radius:.4f} m); the path must be drawn on it"
        )
    for i in np.linspace(0, len(A) - 1, min(len(A), 12)).astype(int):
        cell.ik(cell.surface_point(A[i, 1:3]))


def demo_metadata(
    cfg: TeachConfig,
    human: HumanParams,
    cell: Workcell,
    index: int,
    argv: list[str],
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    md: dict[str, Any] = {
        "version": __version__,
        "command": " ".join(argv),
        "mode": cfg.mode,
        "task": "square" if cfg.path is None else "path",
        "seed": cfg.seed,
        "demo_index": index,
        "template": cell.scene.template.tolist(),
        "demonstrator": human.to_dict(),
        "config": cfg.to_dict(),
        "control_rate": cfg.sim.control_rate,
    }
    md.update(extra or {})
    return md


def run_demo(
    cell: Workcell,
    hand: SimulatedHand,
    ctrl_cfg: ControllerConfig,
    plan: Plan,
    out: Path | None,
    metadata: dict[str, Any],
    cfg: TeachConfig,
    rng: np.random.Generator,
    index: int,
    on_tick: Callable[[float], None] | None = None,
    extra_hooks: list[Any] | None = None,
    duration: float | None = None,
    recorder: Recorder | None = None,
    until: Callable[[Simulation], bool] | None = None,
) -> tuple[DemoStats, Path | None]:
    """One demonstration. The log is finished (complete or not) whatever happens.

    ``extra_hooks`` run between the robot hook and the logger, or, when they have an attribute
    ``first = True``, before the hand and the robot (e.g. a DMP setting the desired pose);
    ``duration`` overrides the plan's; ``until(sim)`` may end the demonstration earlier."""
    hm = hand.p.hand_mass
    ctrl = controller_for(cell, ctrl_cfg, hm)
    robot = RobotHook(cell, ctrl, FTSensor(cell.scene.model, cell.scene.tool, rng))
    hh = HandHook(cell, hand, hm)
    if hand.follow:
        hh.guide = ctrl
    rec = Recorder() if recorder is None else recorder
    log = McapLog(out, metadata) if out is not None else None
    lh = LogHook(
        cell,
        log,
        robot,
        hh,
        ctrl_cfg.mode if cfg.mode == "iakt" else cfg.mode,
        cfg.sim.tf_rate,
        rec,
    )
    extra = list(extra_hooks or [])
    first = [h for h in extra if getattr(h, "first", False)]
    for h in first:
        h.bind(robot)
    hooks = [*first, hh, robot, *[h for h in extra if not getattr(h, "first", False)], lh]
    sim = Simulation(cell.scene.model, 1.0 / cfg.sim.control_rate, hooks)
    sim.reset(cell.q_start)
    duration = (plan.duration if duration is None else duration) + cfg.sim.settle_time
    cb = (lambda s: on_tick(s.t)) if on_tick is not None else None
    try:
        sim.run(duration, cb, until)
    except SimulationFault as exc:
        path = log.close(False, str(exc), sim.t) if log else None
        raise SimulationFault(f"demo {index}: {exc}; log kept at {path}") from None
    except KeyboardInterrupt:
        path = log.close(False, "interrupted", sim.t) if log else None
        raise
    except BaseException as exc:
        if log:
            log.close(False, f"{exc.__class__.__name__}: {exc}", sim.t)
        raise
    felt = hand.end_repetition()
    path = log.close(True) if log else None
    st = stats_from(rec, cell.scene.template, hand, felt, index, str(path), True)
    return st, path


@dataclass
class TeachSession:
    """Everything a teach run needs, validated before anything is simulated or written."""

    cfg: TeachConfig
    human: HumanParams
    cell: Workcell
    rec_path: np.ndarray | None


def prepare_teach(cfg: TeachConfig) -> TeachSession:
    """Validate the inputs (demonstrator, path file, workspace) and build the workcell."""
    human = demonstrator(cfg.human.demonstrator, cfg.seed, cfg.human.participant)
    rec_path = read_path_csv(Path(cfg.path)) if cfg.path is not None else None
    start_xy = rec_path[0, 1:3] if rec_path is not None else None
    if rec_path is not None:
        _check_on_paper(rec_path, str(cfg.path))
    cell = make_workcell(human.hand_mass, cfg.human.grasp, start_xy)
    if rec_path is not None:
        validate_path(cell, rec_path, str(cfg.path))
    return TeachSession(cfg, human, cell, rec_path)


def summary_header(cfg: TeachConfig, ses: TeachSession, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The part of ``summary.json`` every teach run shares; ``rows`` fills in as demos finish."""
    return {
        "version": __version__,
        "config": cfg.to_dict(),
        "seed": cfg.seed,
        "demonstrator": ses.human.to_dict(),
        "template": ses.cell.scene.template,
        "apparent_mass_kg": ses.cell.apparent_mass,
        "demos": rows,
        "status": "running",
    }


def run_teach(
    cfg: TeachConfig,
    out_dir: Path,
    argv: list[str] | None = None,
    progress: Callable[[int, float, float], None] | None = None,
    on_demo: Callable[[DemoStats], None] | None = None,
    session: TeachSession | None = None,
) -> dict[str, Any]:
    """Run ``cfg.demos`` demonstrations; writes ``demo_NN.mcap`` and ``summary.json``."""
    argv = list(sys.argv) if argv is None else argv
    ses = prepare_teach(cfg) if session is None else session
    human, cell, rec_path = ses.human, ses.cell, ses.rec_path
    rng = np.random.default_rng(cfg.seed)
    hand = SimulatedHand(human, rng, cell.apparent_mass, 1.0 / cfg.sim.control_rate)
    ctrl_cfg = ControllerConfig(mode=cfg.mode, control_period=1.0 / cfg.sim.control_rate)
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    summary = summary_header(cfg, ses, rows)
    try:
        for i in range(1, cfg.demos + 1):
            if rec_path is not None:
                plan = recorded_plan(rec_path)
                hand.use_plan(plan, cell.surface_point(rec_path[0, 1:3])[2])
            else:
                plan = hand.new_square(cell.scene.template, cell.surface_point(cell.scene.template[0, :2])[2])
            total = plan.duration + cfg.sim.settle_time
            md = demo_metadata(cfg, human, cell, i, argv, {"internal_model_kg": hand.m_hat})
            tick = (lambda t, i=i, total=total: progress(i, t, total)) if progress else None
            st, _ = run_demo(
                cell, hand, ctrl_cfg, plan, out_dir / f"demo_{i:02d}.mcap", md, cfg, rng, i, tick
            )
            rows.append(st.row())
            if on_demo is not None:
                on_demo(st)
            write_json_atomic(out_dir / "summary.json", summary)
        summary["status"] = "complete"
    except (IaktError, KeyboardInterrupt) as exc:
        summary["status"] = f"stopped: {exc.__class__.__name__}: {exc}"
        write_json_atomic(out_dir / "summary.json", summary)
        raise
    write_json_atomic(out_dir / "summary.json", summary)
    return summary
