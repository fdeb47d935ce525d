"""The analysis step: ``results.md``, ``results.csv`` and figures from the runs' logs.

Every metric comes from ``iakt evaluate``'s code: :func:`iakt_cli.procedures.evaluate.evaluate`
on each log (the per-log numbers it prints, :data:`~iakt_cli.procedures.evaluate.SCALARS`, and
the per-corner cut and turn onset, see :func:`log_metrics`) and
:func:`~iakt_cli.procedures.evaluate.group_test` for the comparisons (Wilcoxon signed-rank when
the groups pair one to one by (seed, participant), else Mann-Whitney U). A log evaluate rejects
is listed with its message, never dropped silently. Nothing here reads a clock: the same runs
give the same bytes.

An analysis is registered under the name an experiment file's ``analysis`` key gives, with a
``check`` (does the experiment have the steps it reads?) and a ``run`` building
:class:`Section` s and figures; ``summary`` (below) fits any experiment.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.atomic import atomic_path, write_text_atomic
from iakt_cli.errors import IaktError, UsageError
from iakt_cli.runner.execute import is_done, run_dir
from iakt_cli.runner.expand import Experiment, RunSpec
from iakt_cli.runner.procedures import REGISTRY, output_path


@dataclass(frozen=True)
class Member:
    """One log of one finished run, with evaluate's per-log result."""

    run_id: str
    key: tuple[int, int | None]  # (seed, participant): the pairing key
    path: Path
    metrics: dict[str, float]  # evaluate's numbers for the log (see log_metrics)
    error: str = ""  # evaluate's message when it rejected the log
    notes: tuple[str, ...] = ()  # evaluate's notes: what it could not compute and why


@dataclass
class Section:
    title: str
    lines: list[str] = field(default_factory=list)


@dataclass
class Results:
    sections: list[Section] = field(default_factory=list)
    rows: list[dict[str, Any]] = field(default_factory=list)  # results.csv, one per (run, log)
    figures: dict[str, Any] = field(default_factory=dict)  # file stem -> matplotlib figure
    notes: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Analysis:
    name: str
    check: Callable[[Experiment], None]
    run: Callable[[Experiment, list[RunSpec], Path], Results]


def log_metrics(row: dict[str, Any]) -> dict[str, float]:
    """The numbers of one of evaluate's per-log rows: every :data:`SCALARS` value it has (the
    names ``iakt evaluate`` prints), then corner K's cut and turn onset as ``corner_K.cut_mm``,
    ``corner_K.turn_onset_mm`` (K from 1, the template's order)."""
    from iakt_cli.procedures.evaluate import scalars

    out = {k: float(v) for k, v in scalars(row).items() if v is not None}
    for c in row.get("corners", []):
        for k in ("cut_mm", "turn_onset_mm"):
            if c[k] is not None:
                out[f"corner_{c['index'] + 1}.{k}"] = float(c[k])
    return out


def member(spec: RunSpec, path: Path) -> Member:
    """Evaluate one log with ``iakt evaluate``'s code (one process: the runner is the pool)."""
    from iakt_cli.config import EvaluateConfig
    from iakt_cli.procedures.evaluate import evaluate

    key = (spec.config["seed"], spec.config["participant"])
    try:
        row = evaluate(EvaluateConfig((path,), workers=1)).logs[0].to_dict()
    except IaktError as exc:
        return Member(spec.run_id, key, path, {}, " ".join(str(exc).split()))
    notes = [
        *row["notes"],
        *(f"corner {c['index'] + 1}: {c['note']}" for c in row.get("corners", []) if c.get("note")),
    ]
    return Member(spec.run_id, key, path, log_metrics(row), notes=tuple(notes))


def metric_order(name: str) -> tuple[int, str]:
    """evaluate's scalars in its order (the headline first), then the per-corner values, then
    anything else (e.g. effort)."""
    from iakt_cli.procedures.evaluate import SCALARS

    names = list(SCALARS)
    if name in names:
        return (names.index(name), "")
    return (len(names) + (0 if name.startswith("corner_") else 1), name)


def run_label(spec: RunSpec) -> str:
    """A run as a figure names it: who (the demonstrator, numbered if a participant) and the
    seed, e.g. ``expert, seed 1`` or ``novice 3, seed 7``."""
    c = spec.config
    who = str(c.get("demonstrator") or "")
    if c.get("participant") is not None:
        who = f"{who} {c['participant']}".strip()
    return f"{who}, seed {c['seed']}" if who else f"seed {c['seed']}"


def step_output(out: Path, spec: RunSpec, condition: str, step: str) -> Path:
    """Where step ``condition/step`` of run ``spec`` wrote its output."""
    kind = next(s["kind"] for s in spec.config["steps"] if s["condition"] == condition and s["name"] == step)
    return output_path(REGISTRY[kind], run_dir(out, spec.run_id) / condition, step)


def result_log(out: Path, spec: RunSpec, condition: str, step: str) -> Path:
    """A step's result log: its ``.mcap``, or in a teach directory the replication if there is
    one, else the last demonstration."""
    p = step_output(out, spec, condition, step)
    if p.suffix == ".mcap":
        return p
    if (p / "replication.mcap").exists():
        return p / "replication.mcap"
    demos = sorted(p.glob("demo_[0-9][0-9].mcap"))
    return demos[-1] if demos else p / "replication.mcap"


def _fmt(v: float, nd: int = 3) -> str:
    return "—" if not np.isfinite(v) else f"{v:.{nd}g}" if abs(v) < 1e-3 or abs(v) >= 1e4 else f"{v:.{nd}f}"


def mean_sd(v: list[float]) -> str:
    """A results table's cell of the values ``v``: ``mean ± SD (n)``, or ``— (0)``."""
    if not v:
        return "— (0)"
    sd = float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")
    return f"{_fmt(float(np.mean(v)))} ± {_fmt(sd)} ({len(v)})"


def test_cells(t: dict[str, Any]) -> str:
    """A results table's test and p cells of a group test's result."""
    return f"{t['name']}{' (paired)' if t['paired'] else ''} | {_fmt(t['p_value'])}"


def compare(
    title: str,
    groups: dict[str, list[Member]],
    paired: bool | None,
    out: Path,
    extra: dict[str, dict[str, float]] | None = None,
    only: tuple[str, ...] | None = None,
) -> Section:
    """Mean ± SD of every metric (or those in ``only``) per group and, for two groups,
    evaluate's test per metric (``paired=None``: paired when the keys match one to one).

    ``extra``: further per-run values (``{run_id: {name: value}}``, e.g. effort from summaries)."""
    from iakt_cli.procedures.evaluate import group_test

    extra = extra or {}
    sec = Section(title)
    names = list(groups)
    vals: dict[str, dict[str, list[tuple[Member, float]]]] = {}
    for g, ms in groups.items():
        for m in ms:
            for k, v in {**m.metrics, **extra.get(m.run_id, {})}.items():
                vals.setdefault(k, {n: [] for n in names}).setdefault(g, []).append((m, v))
    counts = ", ".join(f"{g}: {sum(not m.error for m in ms)} of {len(ms)} logs" for g, ms in groups.items())
    sec.lines.append(f"Logs evaluated — {counts}.")
    notes: dict[str, int] = {}
    for ms in groups.values():
        for m in ms:
            if m.error:
                sec.lines.append(f"- not evaluated: `{m.path.relative_to(out)}` — {m.error}")
            for n in m.notes:
                notes[n] = notes.get(n, 0) + 1
    sec.lines += [f"- `iakt evaluate` noted on {c} log(s): {n}" for n, c in sorted(notes.items())]
    two = len(names) == 2
    head = (
        "| metric | " + " | ".join(f"{g} (mean ± SD, n)" for g in names) + (" | test | p |" if two else " |")
    )
    sec.lines += ["", head, "|" + "---|" * (len(names) + 1 + 2 * two)]
    for k in sorted(vals, key=metric_order):
        if only is not None and k not in only:
            continue
        row = f"| {k} | " + " | ".join(mean_sd([x for _, x in vals[k][g]]) for g in names) + " |"
        if two:
            a, b = (vals[k][g] for g in names)
            if len(a) >= 2 and len(b) >= 2 and not k.endswith(".n"):  # no test on sample counts
                mem = {
                    g: [{"path": str(m.path), "key": m.key, "value": x} for m, x in vals[k][g]] for g in names
                }
                row += f" {test_cells(group_test(mem, paired))} |"
            else:
                row += " — | — |"
        sec.lines.append(row)
    return sec


def rows_of(
    groups: dict[str, list[Member]], out: Path, extra: dict[str, dict[str, float]] | None = None
) -> list[dict[str, Any]]:
    rows = []
    for g, ms in groups.items():
        for m in ms:
            base = {
                "group": g,
                "run": m.run_id,
                "seed": m.key[0],
                "participant": m.key[1],
                "log": str(m.path.relative_to(out)),
                "error": m.error,
            }
            rows.append({**base, **m.metrics, **(extra or {}).get(m.run_id, {})})
    return rows


def presence_notes(groups: dict[str, list[Member]]) -> list[str]:
    """Say which of the task-layer metrics evaluate did not return for these logs."""
    keys = {k for ms in groups.values() for m in ms for k in m.metrics}
    notes = []
    for word, what in (("coverage", "coverage"), ("corner", "corner cut"), ("onset", "turn onset")):
        if not any(word in k for k in keys):
            notes.append(f"`iakt evaluate` returned no {what} metric for these logs; not reported.")
    return notes


def analyse(
    exp: Experiment,
    runs: list[RunSpec],
    out: Path,
    analysis: Analysis,
    command: str,
    formats: tuple[str, ...] = ("png",),
) -> tuple[Path, list[str]]:
    """Run ``analysis`` (the experiment's) over its finished runs; write results.md/.csv and
    figures (each in every one of ``formats``, :mod:`~iakt_cli.runner.figure_files`).
    ``command``: the command line that ran it, as results.md records it."""
    from iakt_cli.runner.figure_files import figure_style, save_figure

    try:
        import matplotlib
    except ImportError:
        raise UsageError(
            "figures need matplotlib, an optional extra: pip install 'iakt_cli[figures]'"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    done = [r for r in runs if is_done(run_dir(out, r.run_id), r.config)]  # stale configs excluded
    missing = [r.run_id for r in runs if r not in done]
    if not done:
        raise IaktError(
            f"{out}: none of the {len(runs)} runs of {exp.name!r} has finished; nothing to analyse"
        )
    with figure_style():
        res = analysis.run(exp, done, out)
        for name, fig in res.figures.items():
            save_figure(fig, out / name, formats)
            plt.close(fig)
    md = [
        f"# {exp.name}",
        "",
        exp.description,
        "",
        f"Command: `{command}`.",
    ]
    md += ["", f"Runs finished: {len(done)} of {len(runs)}."]
    if missing:
        md.append(f"**Incomplete**: not finished (failed or not run): {', '.join(missing)}.")
    for s in res.sections:
        md += ["", f"## {s.title}", "", *s.lines]
    if res.notes:
        md += ["", "## Notes", "", *[f"- {n}" for n in res.notes]]
    if res.figures:
        files = [f"`{n}.{f}`" for n in sorted(res.figures) for f in formats]
        md += ["", "## Figures", "", *[f"- {f}" for f in files]]
    with atomic_path(out / "results.csv") as tmp:
        pd.DataFrame(res.rows).to_csv(tmp, index=False)
    write_text_atomic(out / "results.md", "\n".join(md) + "\n")
    return out / "results.md", res.notes


# --- the generic analysis: the last step of every condition, conditions compared -------------


def any_experiment(exp: Experiment) -> None:
    """The check of an analysis that reads whatever the experiment has."""


def _summary(exp: Experiment, done: list[RunSpec], out: Path) -> Results:
    from iakt_cli.runner.figures import paths_figure

    groups: dict[str, list[Member]] = {}
    for cond, steps in exp.conditions.items():
        last = steps[-1].name
        groups[cond] = [member(r, result_log(out, r, cond, last)) for r in done if cond in r.config["order"]]
    res = Results()
    res.sections.append(compare("Per condition (last step's log)", groups, None, out))
    res.rows = rows_of(groups, out)
    res.notes = presence_notes(groups)
    label = {r.run_id: run_label(r) for r in done}
    res.figures["paths"] = paths_figure(
        {g: [(label[m.run_id], m.path) for m in ms if not m.error] for g, ms in groups.items()},
        f"{exp.name}: the last step's paths per condition",
    )
    return res


SUMMARY = Analysis("summary", any_experiment, _summary)
