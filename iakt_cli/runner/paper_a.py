"""Paper A's analyses (METHODS.md, "Experiment set-ups"): A1 ``dtw``, A2 ``expert``, A3 ``users``.

Each reads the replication logs of its runs through ``iakt evaluate``'s code (see
:mod:`iakt_cli.runner.analysis`) and draws the paper's figure in kind from the logs.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from iakt_cli.runner.analysis import (
    Analysis,
    Member,
    Results,
    compare,
    member,
    presence_notes,
    register_analysis,
    result_log,
    rows_of,
    step_output,
)
from iakt_cli.runner.expand import RunSpec
from iakt_cli.runner.figures import overlay_figure, paired_figure, paths_figure
from iakt_cli.runner.params import fail
from iakt_cli.runner.schema import Experiment

DISTANCE = "template_distance_mm.mean"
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


def _ok(ms: list[Member]) -> list[Path]:
    return [m.path for m in ms if not m.error]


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
        panels = [
            (
                r.run_id,
                {
                    "DTW": result_log(out, r, cond, "replay_dtw"),
                    "no DTW": result_log(out, r, cond, "replay_raw"),
                },
            )
            for r in runs[:MAX_PANELS]
            if all(not m.error for g in groups.values() for m in g if m.run_id == r.run_id)
        ]
        res.figures[f"dtw_{cond}_overlay.png"] = overlay_figure(
            panels, "A1: primitive from the last three demonstrations"
        )
        res.figures[f"dtw_{cond}_distance.png"] = paired_figure(
            _values(groups, DISTANCE), "template distance [mm]", "A1: DTW vs no DTW (paired by run)"
        )
    res.notes.append(
        "Both primitives are learned by `iakt learn` (the same code as the procedure) from the "
        "last three IAKT demonstrations; 'no DTW' skips the crosswarping."
    )
    return res


# --- A2: the expert ---------------------------------------------------------------------------


def _check_expert(exp: Experiment) -> None:
    _require(exp, ("gravity", "iakt"), {"teach": "iakt"})


def _expert(exp: Experiment, done: list[RunSpec], out: Path) -> Results:
    res = Results()
    groups = {
        c: [member(r, result_log(out, r, c, "teach")) for r in done if c in r.config["order"]]
        for c in ("gravity", "iakt")
    }
    # the trials are separate teaching sessions: compared as independent samples
    res.sections.append(compare("Replication at 4000 N/m: gravity compensation vs IAKT", groups, False, out))
    res.rows = rows_of(groups, out)
    res.notes += presence_notes(groups)
    for c, ms in groups.items():
        res.figures[f"expert_{c}.png"] = paths_figure({c: _ok(ms)}, f"A2: the expert's replications, {c}")
    res.figures["expert_distance.png"] = paired_figure(
        _values(groups, DISTANCE), "template distance [mm]", "A2: expert"
    )
    res.notes.append(
        "Trials are independent runs (one seed each): what the simulated person learns does "
        "not carry over from trial to trial (no procedure support yet); the test is unpaired."
    )
    return res


# --- A3: the novices --------------------------------------------------------------------------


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
    per_case = {
        c: [Member(f"{c}/{m.run_id}", m.key, m.path, m.metrics, m.error) for m in ms]
        for c, ms in groups.items()
    }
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
        compare("Template distance by case and order", by_order, False, out, only=(DISTANCE,))
    )
    res.rows = rows_of(per_case, out, extra)
    res.notes += presence_notes(groups)
    res.figures["users_paths.png"] = paths_figure(
        {c: _ok(ms) for c, ms in groups.items()}, "A3: learned trajectories"
    )
    res.figures["users_distance.png"] = paired_figure(
        _values(groups, DISTANCE), "template distance [mm]", "A3: novices"
    )
    work = {c: {m.key: extra[m.run_id]["effort.work_positive_J"] for m in ms} for c, ms in per_case.items()}
    res.figures["users_effort.png"] = paired_figure(work, "positive hand work [J]", "A3: effort per case")
    res.notes.append(
        "Counterbalancing is recorded (each run's `order`), but learning does not carry over between "
        "the cases and the warm-ups are not run: the procedures cannot pass the simulated person "
        "on yet, so the order cannot matter here."
    )
    return res


register_analysis(Analysis("dtw", _check_dtw, _dtw))
register_analysis(Analysis("expert", _check_expert, _expert))
register_analysis(Analysis("users", _check_users, _users))
