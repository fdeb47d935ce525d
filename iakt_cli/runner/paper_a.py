"""Paper A's analyses (METHODS.md, "Experiment set-ups"): A1 ``dtw``, A2 ``expert``, A3
``users``, and ``sensitivity`` (A2's comparison as one estimated parameter moves).

Each reads the replication logs of its runs through ``iakt evaluate``'s code (see
:mod:`iakt_cli.runner.analysis`) and draws the paper's figure in kind from the logs.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.runner.analysis import (
    Analysis,
    Member,
    Results,
    Section,
    compare,
    mean_sd,
    member,
    presence_notes,
    result_log,
    rows_of,
    run_label,
    step_output,
    test_cells,
)
from iakt_cli.runner.expand import Experiment, RunSpec
from iakt_cli.runner.figures import overlay_figure, paired_figure, paths_figure
from iakt_cli.runner.params import fail

DISTANCE = "template_distance_mm"
COVERAGE = "coverage"
MAX_PANELS = 6


def _require(exp: Experiment, conds: tuple[str, ...], steps: dict[str, str]) -> None:
    """Every condition of ``conds`` exists and has the steps ``{name: kind}``."""
    for c in conds:
        if c not in exp.conditions:
            raise fail(
                exp.source,
                "analysis",
                f"{exp.analysis!r} needs a condition {c!r}; defined: {', '.join(exp.conditions)}",
            )
        have = {s.name: s.kind for s in exp.conditions[c]}
        for name, kind in steps.items():
            if have.get(name) != kind:
                raise fail(
                    exp.source,
                    f"conditions.{c}",
                    f"analysis {exp.analysis!r} needs a step {name!r} of kind {kind!r}",
                )


def _values(groups: dict[str, list[Member]], key: str) -> dict[str, dict[Any, float]]:
    return {g: {m.key: m.metrics[key] for m in ms if key in m.metrics} for g, ms in groups.items()}


# --- A1: DTW --------------------------------------------------------------------------------


def _check_dtw(exp: Experiment) -> None:
    _require(exp, tuple(exp.conditions), {"replay_dtw": "replay", "replay_raw": "replay"})


def _dtw(exp: Experiment, done: list[RunSpec], out: Path) -> Results:
    res = Results()
    for cond in exp.conditions:
        runs = [r for r in done if cond in r.config["order"]]
        groups = {
            "DTW": [member(r, result_log(out, r, cond, "replay_dtw")) for r in runs],
            "no DTW": [member(r, result_log(out, r, cond, "replay_raw")) for r in runs],
        }
        res.sections.append(
            compare(f"{cond}: replications at 4000 N/m, learned with vs without DTW", groups, None, out)
        )
        res.rows += [{"condition": cond, **row} for row in rows_of(groups, out)]
        res.notes += presence_notes(groups)
        panels = [  # each group holds one member per run, its log the step's result_log
            (run_label(r), {g: m.path for g, ms in groups.items() for m in ms if m.run_id == r.run_id})
            for r in runs[:MAX_PANELS]
            if all(not m.error for g in groups.values() for m in g if m.run_id == r.run_id)
        ]
        res.figures[f"dtw_{cond}_overlay"] = overlay_figure(
            panels, "A1: replications at 4000 N/m of the primitive from the last three demonstrations"
        )
        res.figures[f"dtw_{cond}_distance"] = paired_figure(
            _values(groups, DISTANCE), "template distance [mm]", "A1: DTW vs no DTW", pair="run"
        )
        res.sections.append(_timing_spread(out, runs, cond))
    res.notes.append(
        "Both primitives are learned by `iakt learn` (the same code as the procedure) from the "
        "last three IAKT demonstrations; 'no DTW' skips the crosswarping."
    )
    return res


def _timing_spread(out: Path, runs: list[RunSpec], cond: str) -> Section:
    """How much the demonstrations the primitives were learned from differ in timing (what the
    alignment has to do): per run the durations [s] of the demonstrations ``model_dtw`` learns
    from (their task intervals, from the teach step's summary) and their coefficient of
    variation (SD / mean, ddof 1)."""
    sec = Section(f"{cond}: timing spread of the demonstrations aligned (their durations)")
    sec.lines += ["| run | durations [s] | CV [%] |", "|---|---|---|"]
    cvs: list[float] = []
    for r in runs:
        step = next(s for s in r.config["steps"] if s["condition"] == cond and s["name"] == "model_dtw")
        names = {Path(str(d)).name for d in step.get("params", {}).get("demos", [])}
        summary = step_output(out, r, cond, "teach") / "summary.json"
        try:
            demos = json.loads(summary.read_text())["demos"]
        except (OSError, ValueError, KeyError):
            sec.lines.append(f"| {r.run_id} | (no teach summary) | — |")
            continue
        dur = [float(d["duration"]) for d in demos if Path(d["path"]).name in names]
        cv = float(np.std(dur, ddof=1) / np.mean(dur)) if len(dur) > 1 else float("nan")
        if np.isfinite(cv):
            cvs.append(100.0 * cv)
        sec.lines.append(f"| {r.run_id} | {', '.join(f'{d:.3f}' for d in dur)} | {100.0 * cv:.2f} |")
    sec.lines += ["", f"Duration CV over the runs: {mean_sd(cvs)} %."]
    return sec


# --- A2: the expert ---------------------------------------------------------------------------


def _trial_steps(exp: Experiment, cond: str) -> list[str]:
    """The teaching steps of ``cond`` named ``teach`` or ``teach_NN`` (a repeated trial)."""
    return [
        s.name
        for s in exp.conditions[cond]
        if s.kind in ("teach", "iakt") and (s.name == "teach" or s.name.startswith("teach_"))
    ]


EXPERT_NAMES = {"gravity": "gravity compensation", "iakt": "IAKT"}


def _check_expert(exp: Experiment) -> None:
    for c in ("gravity", "iakt"):
        _require(exp, (c,), {})
        steps = {s.name: s.kind for s in exp.conditions[c]}
        if not _trial_steps(exp, c) or any(steps[n] != "iakt" for n in _trial_steps(exp, c)):
            raise fail(
                exp.source, f"conditions.{c}", "analysis 'expert' needs teaching steps 'teach' of kind 'iakt'"
            )


def _expert(exp: Experiment, done: list[RunSpec], out: Path) -> Results:
    from iakt_cli.runner.figures import trials_figure

    res = Results()
    groups: dict[str, list[Member]] = {}
    trial_of: dict[str, int] = {}
    for c in ("gravity", "iakt"):
        groups[c] = []
        for r in done:
            if c not in r.config["order"]:
                continue
            for k, name in enumerate(_trial_steps(exp, c), 1):
                m = replace(member(r, result_log(out, r, c, name)), run_id=f"{r.run_id}/{name}")
                trial_of[m.run_id] = k
                groups[c].append(m)
    # the trials are separate teaching sessions of one person: compared as independent samples
    res.sections.append(
        compare(
            "Replication at 4000 N/m: gravity compensation vs IAKT (one row per trial)", groups, False, out
        )
    )
    extra = {m.run_id: {"trial": float(trial_of[m.run_id])} for ms in groups.values() for m in ms}
    res.rows = rows_of(groups, out, extra)
    res.notes += presence_notes(groups)
    res.figures["expert_paths"] = paths_figure(  # side by side, on one range
        {
            EXPERT_NAMES[c]: [(f"trial {trial_of[m.run_id]}", m.path) for m in ms if not m.error]
            for c, ms in groups.items()
        },
        "A2: the expert's replications at 4000 N/m",
    )
    res.figures["expert_trials"] = trials_figure(
        {
            EXPERT_NAMES[c]: [(trial_of[m.run_id], m.metrics[DISTANCE]) for m in ms if DISTANCE in m.metrics]
            for c, ms in groups.items()
        },
        "template distance [mm]",
        "A2: the expert, trial by trial (learning carried over)",
    )
    res.notes.append(
        "Each condition is one series of trials by the expert: trial k starts from the internal "
        "model of the tool's inertia that trial k - 1 ended with (the only thing the simulated "
        "person learns) and has its own random stream; the test treats the trials as independent "
        "samples (Mann-Whitney U)."
    )
    return res


# --- A3: the novices --------------------------------------------------------------------------


CASES = {"A": "case A (gravity, batch)", "B": "case B (IAKT)"}


def _check_users(exp: Experiment) -> None:
    if exp.session is None:
        raise fail(exp.source, "session", "analysis 'users' needs a [session] with conditions A and B")
    _require(exp, ("A", "B"), {"teach": "iakt"})


def effort(summary_path: Path) -> dict[str, float]:
    """The person's effort over a teaching trial from its ``summary.json``: total positive and
    net hand work [J], duration-weighted mean and peak hand force [N], duration [s]."""
    s = json.loads(summary_path.read_text())
    rows = s["demos"]
    dur = sum(r["duration"] for r in rows)
    return {
        "effort.work_positive_J": sum(r["human_work_positive"] for r in rows),
        "effort.work_J": sum(r["human_work"] for r in rows),
        "effort.mean_force_N": sum(r["human_force_mean"] * r["duration"] for r in rows) / dur,
        "effort.peak_force_N": max(r["human_force_peak"] for r in rows),
        "effort.duration_s": dur,
    }


def _users(exp: Experiment, done: list[RunSpec], out: Path) -> Results:
    res = Results()
    groups = {c: [member(r, result_log(out, r, c, "teach")) for r in done] for c in ("A", "B")}
    extra = {
        f"{c}/{r.run_id}": effort(step_output(out, r, c, "teach") / "summary.json")
        for c in ("A", "B")
        for r in done
    }
    # compare() looks extra values up by run id; a run holds both cases, so key them per case
    per_case = {c: [replace(m, run_id=f"{c}/{m.run_id}") for m in ms] for c, ms in groups.items()}
    res.sections.append(
        compare(
            "Case A (gravity, batch) vs case B (IAKT 200/400/800 N/m), paired by participant",
            per_case,
            None,
            out,
            extra,
        )
    )
    order = {r.run_id: "A first" if r.config["order"][0] == "A" else "B first" for r in done}
    by_order = {
        f"{c}, {o}": [m for m in ms if order[m.run_id] == o]
        for c, ms in groups.items()
        for o in ("A first", "B first")
    }
    by_order = {k: v for k, v in by_order.items() if v}
    res.sections.append(
        compare("Template distance by case and order", by_order, False, out, only=(DISTANCE, COVERAGE))
    )
    res.rows = rows_of(per_case, out, extra)
    res.notes += presence_notes(groups)
    res.figures["users_paths"] = paths_figure(
        {
            CASES[c]: [(f"participant {m.key[1]}", m.path) for m in ms if not m.error]
            for c, ms in groups.items()
        },
        "A3: every participant's executed result",
    )
    res.figures["users_distance"] = paired_figure(
        {CASES[c]: v for c, v in _values(groups, DISTANCE).items()},
        "template distance [mm]",
        "A3: novices",
        pair="participant",
    )
    work = {
        CASES[c]: {m.key: extra[m.run_id]["effort.work_positive_J"] for m in ms} for c, ms in per_case.items()
    }
    res.figures["users_effort"] = paired_figure(
        work, "positive hand work [J]", "A3: effort per case", pair="participant"
    )
    warm = {c: [s.name for s in exp.conditions[c] if s.name != "teach"] for c in ("A", "B")}
    res.notes.append(
        "Each participant is one run: the cases in the counterbalanced order (each run's `order`), "
        f"each with its warm-up ({'; '.join(f'{c}: ' + (', '.join(w) or 'none') for c, w in warm.items())}) "
        "before the teaching trial; every teaching step is a trial of the same person, starting "
        "from the internal model the previous one ended with, so learning carries over between "
        "the cases. Effort: the teaching trial's hand work and force, from its summary.json."
    )
    return res


# --- sensitivity: A2's comparison as one estimated parameter moves ---------------------------

HAND_FIELD = {"hand_stiffness": "stiffness"}  # runner parameter -> HumanParams field


def _check_sensitivity(exp: Experiment) -> None:
    _require(exp, ("gravity", "iakt"), {"teach": "iakt"})
    for i, v in enumerate(exp.variants):
        if len(v) > 1:
            raise fail(
                exp.source, f"list[{i}]", "a sensitivity variant moves one parameter (or none: the baseline)"
            )


def _profile_value(out: Path, r: RunSpec, param: str) -> float | None:
    """The value ``param`` had in run ``r``: a teach config's own value (the robot's, e.g. its
    joint friction or VTD's alpha) from its summary's config, else the person's from its
    demonstrator."""
    s = json.loads((step_output(out, r, r.config["order"][0], "teach") / "summary.json").read_text())
    own = s["config"].get(param)
    v = own if isinstance(own, int | float) else s["demonstrator"].get(HAND_FIELD.get(param, param))
    return None if v is None else float(v)


SENSITIVITY_METRICS = ((DISTANCE, "template distance [mm]"), (COVERAGE, "coverage"))


def _variant_row(
    key: str, value: float, vals: dict[str, list[float]], members: dict[str, list[dict[str, Any]]]
) -> str:
    """One table row: the variant, mean ± SD per condition, IAKT − gravity and the test."""
    from iakt_cli.procedures.evaluate import group_test

    cells = [mean_sd(v) for v in vals.values()]
    diff = float(np.mean(vals["iakt"]) - np.mean(vals["gravity"])) if all(vals.values()) else float("nan")
    test = "— | —"
    if all(len(v) >= 2 for v in vals.values()):
        test = test_cells(group_test(members, None))
    shown = "profile" if key == "baseline" else f"{value:g}"
    return f"| {key} | {shown} | {cells[0]} | {cells[1]} | {diff:+.3f} | {test} |"


def _sensitivity(exp: Experiment, done: list[RunSpec], out: Path) -> Results:
    from iakt_cli.runner.figures import sensitivity_figure

    res = Results()
    by_variant: dict[int, list[RunSpec]] = {}
    for r in done:
        by_variant.setdefault(exp.variants.index(r.config["variant"]), []).append(r)
    # metric -> parameter -> [(value, condition -> values)]
    points: dict[str, dict[str, list[tuple[float, dict[str, list[float]]]]]] = {
        k: {} for k, _ in SENSITIVITY_METRICS
    }
    baseline: dict[str, dict[str, list[float]]] = {}
    base_runs: list[RunSpec] = []
    head = "| parameter | value | gravity (mean ± SD, n) | IAKT (mean ± SD, n) | IAKT − gravity | test | p |"
    tables = {k: [head, "|---|---|---|---|---|---|---|"] for k, _ in SENSITIVITY_METRICS}
    for vi in sorted(by_variant):
        runs = by_variant[vi]
        groups = {
            c: [member(r, result_log(out, r, c, "teach")) for r in runs if c in r.config["order"]]
            for c in ("gravity", "iakt")
        }
        res.rows += [{"variant": vi + 1, **row} for row in rows_of(groups, out)]
        ((key, value),) = exp.variants[vi].items() if exp.variants[vi] else (("baseline", float("nan")),)
        for metric, _ in SENSITIVITY_METRICS:
            vals = {c: [m.metrics[metric] for m in ms if metric in m.metrics] for c, ms in groups.items()}
            members = {
                c: [
                    {"path": str(m.path), "key": m.key, "value": m.metrics[metric]}
                    for m in ms
                    if metric in m.metrics
                ]
                for c, ms in groups.items()
            }
            tables[metric].append(_variant_row(key, value, vals, members))
            if not exp.variants[vi]:
                baseline[metric] = vals
            else:
                points[metric].setdefault(key, []).append((float(value), vals))
        if not exp.variants[vi]:
            base_runs = runs
    for metric, label in SENSITIVITY_METRICS:
        sec = Section(f"Replication's {label} per variant (one parameter moved at a time)")
        sec.lines = tables[metric]
        res.sections.append(sec)
    verdicts = Section("Does the comparison flip inside a parameter's range?")
    panels: dict[str, dict[str, list[tuple[float, dict[str, list[float]]]]]] = {}
    for metric, label in SENSITIVITY_METRICS:
        for key, pts in points[metric].items():
            param = key.partition(".")[2]
            if metric in baseline and base_runs:
                v0 = _profile_value(out, base_runs[0], param)
                if v0 is not None:
                    pts = [*pts, (v0, baseline[metric])]
            pts.sort(key=lambda p: p[0])
            signs = {
                float(np.sign(np.mean(v["iakt"]) - np.mean(v["gravity"]))) for _, v in pts if all(v.values())
            }
            word = "**flips**" if len(signs - {0.0}) > 1 else "does not flip"
            span = f"{pts[0][0]:g} .. {pts[-1][0]:g}"
            verdicts.lines.append(
                f"- {param} over {span}: IAKT − gravity in {label} {word} ({len(pts)} values)"
            )
            panels.setdefault(param, {})[label] = pts
    res.sections.append(verdicts)
    for param, by_label in panels.items():  # one figure per parameter, a panel per metric
        res.figures[f"sensitivity_{param}"] = sensitivity_figure(by_label, param, EXPERT_NAMES)
    res.notes.append(
        "Each variant moves one estimated parameter (the demonstrator's or the robot's, "
        "docs/PARAMETERS.md) away from the profile and the robot's defaults; the baseline row is "
        "those themselves. With few seeds per variant the p-values are only indicative."
    )
    return res


ANALYSES = (
    Analysis("dtw", _check_dtw, _dtw),
    Analysis("expert", _check_expert, _expert),
    Analysis("users", _check_users, _users),
    Analysis("sensitivity", _check_sensitivity, _sensitivity),
)
