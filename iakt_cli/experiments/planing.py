"""``iakt planing``: paper B's experiment end to end.

1. Demonstration: in gravity compensation the simulated human grasps the handles above the F/T
   sensor, reaches the plank and makes ``strokes`` strokes (the task's plan); pose and F/T in one
   phase, at paper B's 500 Hz. Or a recorded demonstration (``--demo``, CSV/MCAP with force
   columns) instead.
2. Learning: paper B's 8-D DMP (x, y, z, qw, qx, qy, qz, f_z; ``N_w`` 500, ``alpha_z`` 2000,
   ``beta_z = alpha_z / 4``, ``alpha_x`` 1.1, amplitude scaling) through ``iakt learn``'s
   :func:`iakt_cli.experiments.learn.learn_files` on the demonstration's log.
3. Reenactment at 500 Hz through :func:`iakt_cli.experiments.replay.replay` (k_c 2000 N/m, the
   rotational stiffnesses of paper B, d_c 0.7, 200 N / 15 Nm, hybrid z force, coupling), on a
   fresh plank of the same seed: ``compliant`` (the DMP's orientation) and/or ``fixed`` (the
   orientation held parallel to the plank, maximally stiff).
   4. Summary: position and orthogonal (z) / longitudinal (x) force RMSE of each reenactment
   against the demonstration after DTW alignment and without, exactly as ``iakt evaluate LOG
   --reference DEMO`` computes them (:func:`iakt_cli.experiments.log_metrics.rmse_against` on the
   logs cut to their task intervals), the share of ticks with the phase coupling active, the
   angular deviation about the longitudinal axis, the wood removed (volume, mass, per stroke) and
   the stalls of every run; the planks' final height fields as ``.npy``.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from iakt_cli import __version__
from iakt_cli.atomic import atomic_path, write_json_atomic
from iakt_cli.config import ORIENTATIONS, LearnConfig, ReplayConfig, load_teach_config
from iakt_cli.controller import ControllerConfig
from iakt_cli.dmp import DMPParams
from iakt_cli.dtw import dtw_align, warp_to_reference
from iakt_cli.errors import InvalidChoiceError, UsageError
from iakt_cli.experiments.learn import learn_files, uniform
from iakt_cli.experiments.log_metrics import rmse_against
from iakt_cli.experiments.replay import replay
from iakt_cli.experiments.teach import TeachSession, demo_metadata, prepare_teach, run_demo
from iakt_cli.experiments.workcell import Workcell, make_workcell
from iakt_cli.human.hand import SimulatedHand
from iakt_cli.outdir import check_dir
from iakt_cli.recordings import FORCE_COLS, QUAT_COLS, Demo, read_demo, task_interval
from iakt_cli.rotations import mat_to_quat, qconj, qlog, qmul
from iakt_cli.signals import summary_status
from iakt_cli.tasks.planing import CONTACT_ON, NEAR_END, R_TOOL_DOWN, PlaningTask

CONDITIONS = ("compliant", "fixed", "both")
RATE = 500.0  # [Hz] paper B's control loop
K_LIN = 2000.0  # [N/m] paper B's reenactment stiffness
DIMS_8D = ("x", "y", "z", "qw", "qx", "qy", "qz", "fz")
REACH_SAMPLES = 12  # points of a recorded demonstration checked for reach


@dataclass
class PlaningSetup:
    """Validated inputs: nothing is written before this exists."""

    conditions: tuple[str, ...]
    strokes: int
    seed: int
    near: float
    out: Path
    demo: Demo | None  # a recorded demonstration, else None (simulate one)
    n_weights: int
    session: TeachSession | None
    orientation: str = "components"  # paper B's four quaternion dimensions, or "quaternion" (Ude)


def prepare_planing(
    condition: str,
    strokes: int,
    demo: Path | None,
    seed: int,
    out: Path,
    near: float | None = None,
    n_weights: int = DMPParams().n_weights,
    orientation: str = "components",
) -> PlaningSetup:
    """Check every input (one-line errors) and build the demonstration's workcell."""
    if condition not in CONDITIONS:
        raise InvalidChoiceError("condition", condition, CONDITIONS)
    if strokes < 1:
        raise UsageError(f"--strokes must be >= 1, got {strokes}")
    if seed < 0:
        raise UsageError(f"--seed must be >= 0, got {seed}")
    if n_weights < 2:
        raise UsageError(f"--n-weights must be >= 2, got {n_weights}")
    if orientation not in ORIENTATIONS:
        raise InvalidChoiceError("orientation", orientation, ORIENTATIONS)
    check_dir(out)
    task = PlaningTask(seed=seed, near=NEAR_END if near is None else near, strokes=strokes)
    try:
        cell = make_workcell(task, 0.0, "tool")
    except UsageError:
        raise UsageError(
            f"the plank (near end {task.near:.3f} m from the base axis) is out of the arm's reach: "
            "the stroke's start has no IK solution with the tool down"
        ) from None
    for p in task.reach_points():
        try:
            cell.ik(p)
        except UsageError:
            raise UsageError(
                f"the plank (near end {task.near:.3f} m from the base axis) is out of the arm's reach: "
                f"the stroke point {np.round(p, 3).tolist()} has no IK solution with the tool down"
            ) from None
    recorded = None
    session = None
    if demo is not None:
        recorded = read_demo(demo)
        missing = [c for c in (*FORCE_COLS,) if c not in recorded.columns]
        if missing:
            raise UsageError(
                f"{demo}: a planing demonstration needs force columns fx, fy, fz "
                f"(missing: {', '.join(missing)})"
            )
        _check_reach(recorded, cell)
        n = len(uniform(task_interval(recorded)[0])[1])
        if n < n_weights:
            raise UsageError(
                f"{demo}: {n} samples are fewer than the {n_weights} basis functions; "
                f"use --n-weights {n} or fewer"
            )
    else:
        cfg = load_teach_config(
            None,
            {
                "mode": "gravity",
                "task": "planing",
                "seed": seed,
                "human.grasp": "wrist",
                "sim.control_rate": RATE,
            },
        )
        session = prepare_teach(cfg, task=task)
    conds = ("compliant", "fixed") if condition == "both" else (condition,)
    return PlaningSetup(conds, strokes, seed, task.near, out, recorded, n_weights, session, orientation)


def _check_reach(d: Demo, cell: Workcell) -> None:
    P = d.positions
    for i in np.linspace(0, len(P) - 1, min(len(P), REACH_SAMPLES)).astype(int):
        try:
            cell.ik(P[i])
        except UsageError:
            raise UsageError(
                f"{d.path}: sample {i + 1} {np.round(P[i], 4).tolist()} is out of the arm's reach "
                "with the tool down"
            ) from None


def save_npy_atomic(path: Path, A: NDArray[np.float64]) -> None:
    """``A`` as ``.npy`` into ``path`` through :func:`iakt_cli.atomic.atomic_path`."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.save(fh, A)


AXES = {"longitudinal": 0, "transversal": 1}  # world x along the plank, y across it


def tilt_about(Q: NDArray[np.float64], axis: int) -> NDArray[np.float64]:
    """Rotation [rad] about world axis ``axis`` (0: the plank's longitudinal x, 1: transversal
    y) of tool orientations ``Q (n, 4)`` (w, x, y, z) relative to the task's tool-down
    orientation: that component of the rotation vector of ``R R0^T``."""
    q = qmul(np.asarray(Q, dtype=np.float64), qconj(mat_to_quat(np.ascontiguousarray(R_TOOL_DOWN))))
    q = q * np.where(q[:, :1] < 0.0, -1.0, 1.0)  # the shorter way round
    return np.asarray(2.0 * qlog(q)[:, axis], dtype=np.float64)


def angular_deviation(run: Demo, ref: Demo, axis: int = 0) -> dict[str, float]:
    """Deviation about a world axis [deg] (default the longitudinal, paper B's measure): the
    run's own RMS and max, the same with the sole on the wood (F/T orthogonal force above the
    contact detector's ``CONTACT_ON``), and its RMS difference from the reference after DTW
    alignment on positions. Both logs cut to their task intervals, as for the RMSEs."""
    run, ref = task_interval(run)[0], task_interval(ref)[0]
    Qr, Qa = ref.cols(QUAT_COLS), run.cols(QUAT_COLS)
    if Qr is None or Qa is None:
        return {}
    ra, rr = tilt_about(Qa, axis), tilt_about(Qr, axis)
    res = dtw_align(ref.positions, run.positions, names=(ref.path, run.path))
    w = warp_to_reference(res.path, ra[:, None], len(ref.t))[:, 0]
    out = {
        "rms_deg": float(np.degrees(np.sqrt(np.mean(ra**2)))),
        "max_deg": float(np.degrees(np.abs(ra).max())),
        "reference_rms_deg": float(np.degrees(np.sqrt(np.mean(rr**2)))),
        "aligned_rms_difference_deg": float(np.degrees(np.sqrt(np.mean((w - rr) ** 2)))),
    }
    for name, d, a in (("on_wood_rms_deg", run, ra), ("reference_on_wood_rms_deg", ref, rr)):
        on = d.col("fz") > CONTACT_ON if "fz" in d.columns else np.zeros(len(a), dtype=bool)
        out[name] = float(np.degrees(np.sqrt(np.mean(a[on] ** 2)))) if on.any() else float("nan")
    return out


def tracking(run: Demo, ref: Demo) -> dict[str, Any]:
    """Paper B's RMSEs: position [m], orthogonal (f_z) and longitudinal (f_x) force [N]; the
    logs as ``iakt evaluate LOG --reference DEMO`` reads them (cut to their task intervals),
    through the same :func:`~iakt_cli.experiments.log_metrics.rmse_against`."""
    run, ref = task_interval(run)[0], task_interval(ref)[0]
    r = rmse_against(run, ref)
    out: dict[str, Any] = {}
    for kind in ("aligned", "unaligned"):
        b = r[kind]
        out[kind] = {
            "position_m": b["position_m"],
            "orthogonal_force_N": b.get("fz_N"),
            "longitudinal_force_N": b.get("fx_N"),
            "transversal_force_N": b.get("fy_N"),
            "orientation_rad": b.get("orientation_rad"),
        }
    out["samples"] = {"run": int(len(run.t)), "reference": int(len(ref.t))}
    return out


def _removal(metrics: dict[str, Any]) -> dict[str, Any]:
    keys = (
        "volume_removed_m3",
        "mass_removed_kg",
        "volume_per_stroke_m3",
        "strokes_cutting",
        "stalls",
        "stall_time_s",
    )
    return {k: metrics.get(k) for k in keys}


def run_planing(
    setup: PlaningSetup,
    command: str = "iakt planing",
    on_stage: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the experiment into ``setup.out`` (claimed by the caller, :func:`iakt_cli.outdir.
    claim_dir` with :data:`iakt_cli.outdir.PLANING_PATTERNS`); ``summary.json`` says how far it
    got (``status``)."""
    out = setup.out
    out.mkdir(parents=True, exist_ok=True)
    say = on_stage or (lambda s: None)
    summary: dict[str, Any] = {
        "version": __version__,
        "command": command,
        "seed": setup.seed,
        "strokes": setup.strokes,
        "plank_near_end_m": setup.near,
        "conditions": list(setup.conditions),
        "status": "running",
    }
    def with_status(status: str) -> dict[str, Any]:
        summary["status"] = status
        return summary

    with summary_status(out / "summary.json", with_status):
        if setup.demo is None:
            say("demonstration")
            demo_path, demo_removed = _simulate_demo(setup, out, command)
            summary["demonstration"] = {"path": str(demo_path), "simulated": True, **demo_removed}
        else:
            demo_path = out / ("demo" + Path(setup.demo.path).suffix.lower())
            shutil.copyfile(setup.demo.path, demo_path)
            summary["demonstration"] = {"path": str(demo_path), "simulated": False, "source": setup.demo.path}
        ref = read_demo(demo_path)
        dims = ",".join(c for c in DIMS_8D if c in ref.columns)
        say("learning")
        model = out / "model.json"
        p = DMPParams()
        summary["model"] = {
            "path": str(model),
            **learn_files(
                LearnConfig(
                    (demo_path,), 1, False, setup.n_weights, p.alpha_z, p.alpha_x, "amplitude", dims,
                    setup.orientation,
                ),
                model,
            ).to_dict(),
        }
        summary["reenactments"] = {}
        for cond in setup.conditions:
            say(f"reenactment ({cond})")
            task = PlaningTask(seed=setup.seed, near=setup.near, strokes=setup.strokes)
            log = out / f"reenact_{cond}.mcap"
            info = replay(
                ReplayConfig(
                    model, stiffness=K_LIN, fixed_orientation=cond == "fixed", rate=RATE, task=task.name,
                    seed=setup.seed,
                ),
                log,
                task=task,
                metadata={"condition": cond, "demonstration": str(demo_path)},
                command=command,
            ).to_dict()
            save_npy_atomic(out / f"plank_{cond}.npy", task.plank.surface)
            run = read_demo(log)
            summary["reenactments"][cond] = {
                "log": str(log),
                "height_field": str(out / f"plank_{cond}.npy"),
                "duration_s": info["duration"],
                "phase_end_s": info["phase_end_s"],
                # the share of control ticks in which the phase coupling C_c was non-zero
                "coupling_fraction": info["coupling_fraction"],
                "tracking_rmse_mm": info["tracking_rmse_mm"],
                "rmse": tracking(run, ref),
                **{f"angular_deviation_{k}": angular_deviation(run, ref, i) for k, i in AXES.items()},
                "removed": _removal(info),
            }
            write_json_atomic(out / "summary.json", summary)
    return summary


def _simulate_demo(setup: PlaningSetup, out: Path, command: str) -> tuple[Path, dict[str, Any]]:
    ses = setup.session
    assert ses is not None
    cfg, cell = ses.cfg, ses.cell
    rng = np.random.default_rng(cfg.seed)
    dt = 1.0 / cfg.sim.control_rate
    hand = SimulatedHand(ses.human, rng, cell.apparent_mass, dt)
    plan = cell.task.plan(ses.human, rng)
    md = demo_metadata(cfg, ses.human, cell, 1, command, {"grasp": "wrist (handles above the F/T sensor)"})
    st, path = run_demo(
        cell,
        hand,
        ControllerConfig(mode="gravity", control_period=dt),
        plan,
        out / "demo.mcap",
        md,
        cfg,
        rng,
        1,
    )
    assert path is not None
    task = cell.task
    assert isinstance(task, PlaningTask)
    save_npy_atomic(out / "plank_demo.npy", task.plank.surface)
    return path, {
        "height_field": str(out / "plank_demo.npy"),
        "duration_s": st.duration,
        "removed": _removal(st.metrics),
    }
