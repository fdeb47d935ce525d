"""Paper B's analysis (METHODS.md, "Experiment set-ups", B): ``planing``.

Per run, the directory of its ``planing`` step (:func:`iakt_cli.procedures.planing.run_planing`)
holds the demonstration ``demo.mcap``, the reenactments ``reenact_compliant.mcap`` /
``reenact_fixed.mcap`` and ``summary.json``. From the logs:

- the RMSEs of each reenactment against the demonstration, by ``iakt evaluate LOG --reference
  DEMO``'s code (:func:`iakt_cli.procedures.evaluate.evaluate`, which cuts both logs to their task
  intervals and calls :func:`~iakt_cli.procedures.log_metrics.rmse_against`): position,
  orthogonal (f_z) and longitudinal (f_x) force, DTW-aligned (paper B's) and unaligned;
- the angular deviation about the longitudinal axis by the planing command's own
  :func:`~iakt_cli.procedures.planing.angular_deviation`;
- the figures (:mod:`~iakt_cli.runner.figures_b`), for the first seeds: paper B's fig. 3 in kind
  (longitudinal position, the angle about the longitudinal axis and the orthogonal force over
  time; demonstration, learned model's reproduction, reenactment and fixed orientation overlaid)
  and fig. 5 in kind (orthogonal and longitudinal force over time and over the longitudinal
  position); across all seeds: the wood removed per stroke and in total, and the force profiles.

The wood removed (volume, mass, strokes that cut) and the stalls are the plank model's
bookkeeping, not in the logs: they are read from the step's ``summary.json``. Mean ± SD over the
seeds; compliant vs fixed with evaluate's :func:`~iakt_cli.procedures.evaluate.group_test`
(paired by seed), when there are at least two seeds.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.errors import IaktError
from iakt_cli.runner.analysis import Analysis, Member, Results, Section, compare, rows_of, step_output
from iakt_cli.runner.expand import Experiment, RunSpec
from iakt_cli.runner.figures_b import (
    ROLES,
    Trace,
    force_profiles_figure,
    forces_figure,
    motion_figure,
    removal_figure,
)
from iakt_cli.runner.params import fail

MAX_FIGURES = 3  # runs drawn (the first seeds)
# evaluate's rmse keys -> the names in results.md / results.csv, with the unit conversion
RMSE = {
    "position_m": ("position_rmse_mm", 1e3),
    "fz_N": ("orthogonal_force_rmse_N", 1.0),
    "fx_N": ("longitudinal_force_rmse_N", 1.0),
}
ROLL = {
    "aligned_rms_difference_deg": "roll_deviation_vs_demo_deg",
    "rms_deg": "roll_rms_deg",
    "on_wood_rms_deg": "roll_on_wood_rms_deg",
    "max_deg": "roll_max_deg",
}
REMOVED = {
    "volume_removed_m3": ("volume_removed_mm3", 1e9),
    "mass_removed_kg": ("mass_removed_mg", 1e6),
    "strokes_cutting": ("strokes_cutting", 1.0),
    "stalls": ("stalls", 1.0),
    "stall_time_s": ("stall_time_s", 1.0),
}


def _removed(r: dict[str, Any]) -> dict[str, float]:
    """The plank model's bookkeeping of a summary.json block, under results.md's names."""
    return {n: float(r[k]) * f for k, (n, f) in REMOVED.items()}


def _check(exp: Experiment) -> None:
    for c, steps in exp.conditions.items():
        if not any(s.kind == "planing" for s in steps):
            raise fail(exp.source, f"conditions.{c}", "analysis 'planing' needs a step of kind 'planing'")


def rmse_metrics(log: Path, demo: Path) -> tuple[dict[str, float], tuple[str, ...]]:
    """``iakt evaluate LOG --reference DEMO``'s RMSEs of one reenactment, aligned (paper B's:
    ``position_rmse_mm`` ...) and unaligned (``..._unaligned``); with evaluate's notes."""
    from iakt_cli.config import EvaluateConfig
    from iakt_cli.procedures.evaluate import evaluate

    row = evaluate(EvaluateConfig((log,), reference=demo, workers=1)).logs[0].to_dict()
    out: dict[str, float] = {}
    for kind, suffix in (("aligned", ""), ("unaligned", "_unaligned")):
        for k, (name, scale) in RMSE.items():
            v = row.get("rmse", {}).get(kind, {}).get(k)
            if v is not None:
                out[name + suffix] = float(v) * scale
    return out, tuple(n for n in row["notes"] if "template" not in n)


def _planing_dirs(exp: Experiment, spec: RunSpec, out: Path) -> list[tuple[str, str, Path]]:
    return [
        (c, s.name, step_output(out, spec, c, s.name))
        for c, steps in exp.conditions.items()
        if c in spec.config["order"]
        for s in steps
        if s.kind == "planing"
    ]


def _tag(cond: str, step: str, n_steps: int) -> str:
    """The group name of a reenactment condition of one planing step."""
    return cond if n_steps == 1 else f"{step}: {cond}"


def _planing(exp: Experiment, done: list[RunSpec], out: Path) -> Results:
    from iakt_cli.procedures.planing import angular_deviation
    from iakt_cli.recordings import read_demo

    res = Results()
    n_steps = sum(s.kind == "planing" for steps in exp.conditions.values() for s in steps)
    groups: dict[str, list[Member]] = {}
    removal: dict[str, list[Member]] = {}
    per_run: list[str] = []
    drawn: list[tuple[int, str, Path]] = []  # (seed, step, directory) of the runs drawn one by one
    # across seeds, per planing step: role -> seed -> wood removed per stroke [mm³], and the dirs
    strokes: dict[str, dict[str, dict[int, list[float]]]] = {}
    dirs: dict[str, dict[int, Path]] = {}
    for spec in done:
        key = (spec.config["seed"], spec.config["participant"])
        for cond, step, d in _planing_dirs(exp, spec, out):
            s = json.loads((d / "summary.json").read_text())
            demo = d / Path(s["demonstration"]["path"]).name  # the run directory may have moved since
            seed = int(spec.config["seed"])
            sname = step if n_steps == 1 else f"{cond}_{step}"
            if len(drawn) < MAX_FIGURES:
                drawn.append((seed, sname, d))
            dirs.setdefault(sname, {})[seed] = d
            dr = s["demonstration"].get("removed")
            if dr is not None:
                strokes.setdefault(sname, {}).setdefault("demo", {})[seed] = _per_stroke(dr)
                g = _tag("demonstration", step, n_steps)
                removal.setdefault(g, []).append(Member(spec.run_id, key, demo, _removed(dr)))
            for rc in s["conditions"]:
                log = d / f"reenact_{rc}.mcap"
                g = _tag(rc, step, n_steps)
                try:
                    m, notes = rmse_metrics(log, demo)
                    dev = angular_deviation(read_demo(log), read_demo(demo), 0)
                    m.update({name: float(dev[k]) for k, name in ROLL.items() if k in dev})
                except IaktError as exc:
                    groups.setdefault(g, []).append(
                        Member(spec.run_id, key, log, {}, " ".join(str(exc).split()))
                    )
                    continue
                groups.setdefault(g, []).append(Member(spec.run_id, key, log, m, notes=notes))
                rr = s["reenactments"][rc]["removed"]
                removal.setdefault(g, []).append(Member(spec.run_id, key, log, _removed(rr)))
                strokes.setdefault(sname, {}).setdefault(rc, {})[seed] = _per_stroke(rr)
                cells = " | ".join(f"{m[n]:.6g}" if n in m else "—" for n in PER_RUN)
                per_run.append(f"| {spec.run_id} | {rc} | {cells} |")
    rmse_names = tuple(n + sfx for n, _ in RMSE.values() for sfx in ("", "_unaligned"))
    for title, gs, only in (
        (
            "RMSE against the demonstration (`iakt evaluate LOG --reference demo.mcap`; DTW-aligned, "
            "and `_unaligned`)",
            groups,
            rmse_names,
        ),
        (
            "Angular deviation about the longitudinal axis [deg] (roll relative to the tool-down "
            "orientation; `roll_deviation_vs_demo_deg`: RMS difference from the demonstration after DTW)",
            groups,
            tuple(ROLL.values()),
        ),
        ("Wood removed and stalls (the plank model's bookkeeping, from each summary.json)", removal, None),
    ):
        res.sections.append(compare(title, gs, True, out, only=only))
    head = ["| run | condition | " + " | ".join(PER_RUN) + " |", "|" + "---|" * (2 + len(PER_RUN))]
    res.sections.append(Section("Per run (DTW-aligned RMSEs)", [*head, *per_run]))
    # results.csv: one row per log, the reenactments' removal joined to their RMSE rows
    removed = {(m.run_id, g): m.metrics for g, ms in removal.items() for m in ms}
    rows = rows_of(groups, out)
    for row in rows:
        row.update(removed.get((row["run"], row["group"]), {}))
    res.rows = rows + [r for r in rows_of(removal, out) if r["group"].endswith("demonstration")]
    for seed, sname, d in drawn:
        res.figures.update(per_seed_figures(d, seed, sname if n_steps > 1 else None))
    for sname, per_role in strokes.items():
        res.figures.update(across_seed_figures(sname if n_steps > 1 else None, per_role, dirs[sname]))
    res.notes.append(
        "RMSEs by `iakt evaluate`'s code on the logs (both cut to their task intervals), the same "
        "numbers `iakt planing` writes into summary.json; the angular deviation by the planing "
        "command's own function; wood removed and stalls from the plank model, via summary.json."
    )
    if len(done) < 2:
        res.notes.append("Fewer than two seeds: no SD and no test.")
    return res


PER_RUN = (
    "position_rmse_mm",
    "orthogonal_force_rmse_N",
    "longitudinal_force_rmse_N",
    "roll_deviation_vs_demo_deg",
)


def _trace(dm: Any) -> Trace:
    """A log (a :class:`~iakt_cli.recordings.Demo` cut to its task interval) as a figure series:
    the sole on the wood where its ``contact`` column says so."""
    from iakt_cli.procedures.planing import tilt_about
    from iakt_cli.recordings import QUAT_COLS

    Q = dm.cols(QUAT_COLS)
    return Trace(
        t=dm.t - dm.t[0],
        x_mm=dm.positions[:, 0] * 1e3,
        angle_deg=None if Q is None else np.degrees(tilt_about(Q, 0)),
        fz=dm.col("fz") if "fz" in dm.columns else None,
        fx=dm.col("fx") if "fx" in dm.columns else None,
        cutting=dm.col("contact") > 0.5 if "contact" in dm.columns else None,
    )


def model_trace(model: Path) -> Trace:
    """The modelled trajectory: the learned DMP's open-loop reproduction (``model.json``), from
    the start of the demonstration's task interval it was learned from: its x, its orientation
    (the quaternion primitive's if the model has one, else its quaternion components,
    renormalized as the reenactment does) and its f_z."""
    from iakt_cli.dmp import rollout
    from iakt_cli.dmp_quat import rollout_quat
    from iakt_cli.model_file import load_model, load_quat_block
    from iakt_cli.procedures.planing import tilt_about
    from iakt_cli.recordings import QUAT_COLS

    dmp, obj = load_model(model)
    t, Y, _ = rollout(dmp)
    dims = list(dmp.dims)
    qdmp = load_quat_block(obj, dmp, model)
    Q: np.ndarray | None = None
    if qdmp is not None:
        Q = rollout_quat(qdmp, dt=dmp.dt, duration=dmp.tau)[1]
    elif all(c in dims for c in QUAT_COLS):
        Q = Y[:, [dims.index(c) for c in QUAT_COLS]]
        Q = Q / np.linalg.norm(Q, axis=1, keepdims=True)
    n = len(t) if Q is None else min(len(t), len(Q))  # both step dt for tau: equal lengths
    return Trace(
        t=t[:n],
        x_mm=Y[:n, dims.index("x")] * 1e3,
        angle_deg=None if Q is None else np.degrees(tilt_about(Q[:n], 0)),
        fz=Y[:n, dims.index("fz")] if "fz" in dims else None,
        sets_range=False,
    )


def traces(d: Path) -> dict[str, Trace]:
    """The series of a planing directory: its demonstration, reenactments (each cut to its task
    interval) and the learned model's reproduction, by role (:data:`~figures_b.ROLES`)."""
    from iakt_cli.recordings import read_demo, task_interval

    out: dict[str, Trace] = {}
    files = {"demo": "demo.mcap", "model": "model.json"}
    for role in ROLES:
        f = d / files.get(role, f"reenact_{role}.mcap")
        if not f.exists():
            continue
        out[role] = model_trace(f) if role == "model" else _trace(task_interval(read_demo(f))[0])
    return out


def _per_stroke(removed: dict[str, Any]) -> list[float]:
    """The wood removed per stroke [mm³] of a summary.json ``removed`` block."""
    return [float(v) * 1e9 for v in removed.get("volume_per_stroke_m3", [])]


def per_seed_figures(d: Path, seed: int, step: str | None) -> dict[str, Any]:
    """Paper B's figs. 3 and 5 in kind for one planing directory ``d`` (seed ``seed``; ``step``:
    the planing step's name when the experiment has several), by file stem."""
    tr = traces(d)
    where = f"seed {seed}" + (f", {step}" if step else "")
    stem = f"seed{seed}" + (f"_{step}" if step else "")
    return {
        f"planing_fig3_motion_{stem}": motion_figure(
            tr, f"B, fig. 3 in kind — {where}: longitudinal position, angle and orthogonal force"
        ),
        f"planing_fig5_forces_{stem}": forces_figure(
            {r: v for r, v in tr.items() if r != "model"},
            f"B, fig. 5 in kind — {where}: forces over time and over the longitudinal position (F/T sensor)",
        ),
    }


def across_seed_figures(
    step: str | None, per_stroke: dict[str, dict[int, list[float]]], dirs: dict[int, Path]
) -> dict[str, Any]:
    """The across-seed figures of one planing step (``step``: its name when the experiment has
    several): wood removed per stroke and in total per series (``per_stroke``: role -> seed ->
    [mm³]), and every seed's force profiles (its directory ``dirs[seed]``), by file stem."""
    seeds = sorted(dirs)
    where = f"seeds {', '.join(map(str, seeds))}" + (f", {step}" if step else "")
    stem = "" if not step else f"_{step}"
    profiles: dict[str, dict[int, Trace]] = {}
    for seed in seeds:
        for role, tr in traces(dirs[seed]).items():
            if role != "model":
                profiles.setdefault(role, {})[seed] = tr
    return {
        f"planing_removed{stem}": removal_figure(per_stroke, f"B: wood removed — {where}"),
        f"planing_force_profiles{stem}": force_profiles_figure(
            profiles, f"B: forces over the longitudinal position — {where}"
        ),
    }


ANALYSES = (Analysis("planing", _check, _planing),)
