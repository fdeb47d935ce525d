"""The ``iakt`` command line: thin typer commands that build a config and call one function.

rich is used here only (progress bars, tables). Every :class:`IaktError` becomes one line on
stderr and its exit code (2 for usage errors); set ``IAKT_DEBUG=1`` to see tracebacks.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from iakt_cli.errors import IaktError

try:  # typer >= 0.20 vendors click
    from typer._click.exceptions import ClickException as _ClickException
except ImportError:  # pragma: no cover - older typer on click
    from click.exceptions import ClickException as _ClickException  # type: ignore[no-redef]

app = typer.Typer(
    add_completion=False,
    pretty_exceptions_enable=False,
    no_args_is_help=True,
    help="Kinesthetic teaching experiments (IAKT, wood planing) on a simulated KUKA LWR4+.",
)
out_console = Console()
err_console = Console(stderr=True)


def _fmt(v: Any, nd: int = 2) -> str:
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


@app.command()
def teach(
    mode: Annotated[str, typer.Option(help="gravity | vtd | iakt")] = "vtd",
    demos: Annotated[int, typer.Option(help="number of demonstrations (>= 1)")] = 1,
    demonstrator: Annotated[str, typer.Option(help="expert | novice")] = "expert",
    participant: Annotated[int | None, typer.Option(help="novice K of the population (>= 1)")] = None,
    grasp: Annotated[str, typer.Option(help="tool (below the F/T sensor) | wrist (above it)")] = "tool",
    path: Annotated[
        Path | None, typer.Option(help="recorded path CSV (t,x,y,z) instead of the square")
    ] = None,
    seed: Annotated[int, typer.Option(help="random seed (>= 0)")] = 0,
    rate: Annotated[float | None, typer.Option(help="control rate [Hz], a divisor of 1000")] = None,
    schedule: Annotated[
        str | None, typer.Option(help="iakt: stiffness [N/m] of demos 2..N, e.g. 200,400,800")
    ] = None,
    learn: Annotated[
        bool,
        typer.Option(
            "--learn",
            help="gravity/vtd: batch-learn one DMP from all demos and replicate it at 4000 N/m",
        ),
    ] = False,
    task: Annotated[str | None, typer.Option(help="the task: square (paper A)")] = None,
    assist_vtd: Annotated[
        bool | None,
        typer.Option("--assist-vtd/--no-assist-vtd", help="iakt: VTD in the assisted demos (default on)"),
    ] = None,
    config: Annotated[Path | None, typer.Option(help="TOML config ([teach], [sim], [human])")] = None,
    out: Annotated[Path, typer.Option(help="output directory")] = Path("runs/teach"),
) -> None:
    """Run demonstrations of the simulated human through the simulated robot."""
    from iakt_cli.config import load_teach_config, parse_schedule
    from iakt_cli.experiments.iakt import run_iakt
    from iakt_cli.experiments.teach import DemoStats, prepare_teach, run_teach

    cfg = load_teach_config(
        config,
        {
            "mode": mode,
            "demos": demos,
            "seed": seed,
            "path": None if path is None else str(path),
            "schedule": None if schedule is None else parse_schedule(schedule),
            "learn": learn or None,
            "task": task,
            "assist_vtd": assist_vtd,
            "human.demonstrator": demonstrator,
            "human.participant": participant,
            "human.grasp": grasp,
            "sim.control_rate": rate,
        },
    )
    session = prepare_teach(cfg)
    table = Table(title=f"iakt teach — {cfg.mode}, {cfg.human.demonstrator}")
    for c in (
        "demo",
        "k_xy [N/m]",
        "duration [s]",
        "mean dist [mm]",
        "max dist [mm]",
        "drawing [%]",
        "peak F_h [N]",
        "mean F_h [N]",
        "work [J]",
    ):
        table.add_column(c, justify="right")
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
    ) as prog:
        task = prog.add_task("demo 1", total=1.0)

        def on_progress(i: int, t: float, total: float) -> None:
            if int(t * 1000) % 100 == 0:
                prog.update(
                    task,
                    description=f"demo {i}/{cfg.demos}",
                    completed=((i - 1) + min(t / total, 1.0)) / cfg.demos,
                )

        def on_demo(st: DemoStats) -> None:
            k = "free" if not st.stiffness or st.stiffness[0] == 0 else f"{st.stiffness[0]:.0f}"
            table.add_row(
                str(st.index),
                k,
                _fmt(st.duration),
                _fmt(st.metrics.get("template_mean_mm", "—")),
                _fmt(st.metrics.get("template_max_mm", "—")),
                _fmt(100 * st.metrics.get("drawing_fraction", float("nan")), 0),
                _fmt(st.human_force_peak),
                _fmt(st.human_force_mean),
                _fmt(st.human_work_positive),
            )

        command = " ".join(sys.argv)
        if cfg.mode == "iakt" or cfg.learn:
            summary = run_iakt(cfg, out, command, on_progress, on_demo, session)
        else:
            summary = run_teach(cfg, out, command, on_progress, on_demo, session)
    out_console.print(table)
    rep = summary.get("replication")
    if rep:
        out_console.print(
            f"replication at 4000 N/m: template distance mean {rep['template_mean_mm']:.2f} mm, "
            f"max {rep['template_max_mm']:.2f} mm; tracking RMSE {rep['tracking_rmse_mm']:.2f} mm"
        )
    out_console.print(f"logs and summary.json in {out}")


@app.command()
def align(
    demos: Annotated[list[Path], typer.Argument(help="demonstrations: .mcap (topic contract) or .csv")],
    out: Annotated[Path, typer.Option(help="output directory for the aligned demonstrations")],
    reference: Annotated[str, typer.Option(help="'last' or the 1-based index of the reference")] = "last",
    window: Annotated[
        float | None, typer.Option(help="Sakoe-Chiba band as a fraction of the longer series")
    ] = None,
    no_crosswarp: Annotated[
        bool, typer.Option("--no-crosswarp", help="single pass onto the reference")
    ] = False,
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable report on stdout")] = False,
    strict: Annotated[
        bool, typer.Option("--strict", help="refuse truncated MCAP logs instead of reading what they hold")
    ] = False,
) -> None:
    """Align demonstrations in time (L1 DTW on positions, crosswarping)."""
    from iakt_cli.experiments.align import align_files

    with _reading(strict):
        report = align_files(demos, out, reference, window, not no_crosswarp)
    if as_json:
        print(json.dumps(report, indent=2))
        return
    t = Table(title="iakt align")
    for c in ("demo", "samples", "DTW before", "L1 after", "path length"):
        t.add_column(c, justify="right")
    for row in report["demos"]:
        t.add_row(
            row["path"],
            str(row["samples"]),
            _fmt(row.get("dtw_distance", "—"), 4),
            _fmt(row.get("distance_after", "—"), 4),
            str(row.get("path_length", "reference")),
        )
    out_console.print(t)
    out_console.print(
        f"mean pairwise L1 distance between aligned demos: "
        f"{report['mean_pairwise_distance']:.6g} (per sample, m)"
    )


@app.command()
def learn(
    demos: Annotated[list[Path], typer.Argument(help="demonstrations: .mcap or .csv")],
    out: Annotated[Path, typer.Option(help="model file to write (.json)")],
    last: Annotated[int, typer.Option(help="learn from the last K demonstrations (paper A: 3)")] = 3,
    no_align: Annotated[bool, typer.Option("--no-align", help="learn from unaligned trajectories")] = False,
    n_weights: Annotated[int, typer.Option(help="basis functions per dimension")] = 500,
    alpha_z: Annotated[float, typer.Option(help="transformation gain alpha_z")] = 2000.0,
    alpha_x: Annotated[float, typer.Option(help="canonical system gain alpha_x")] = 1.1,
    scaling: Annotated[str, typer.Option(help="amplitude (paper B) | goal (paper A)")] = "amplitude",
    dims: Annotated[
        str,
        typer.Option(help="comma list of dimensions among x,y,z,qw,qx,qy,qz,fz; 'auto' = all present"),
    ] = "auto",
    orientation: Annotated[
        str, typer.Option(help="components (the papers: 4 independent dims) | quaternion (Ude et al. 2014)")
    ] = "components",
    strict: Annotated[
        bool, typer.Option("--strict", help="refuse truncated MCAP logs instead of reading what they hold")
    ] = False,
) -> None:
    """Learn a DMP from demonstrations by locally weighted regression."""
    from iakt_cli.experiments.learn import learn_files

    with _reading(strict):
        info = learn_files(
            demos, out, last, not no_align, n_weights, alpha_z, alpha_x, scaling, dims, orientation
        )
    out_console.print(
        f"model with dimensions {', '.join(info['dims'])} from {info['n_demos']} "
        f"demonstration(s), tau = {info['tau']:.3f} s, written to {out}"
    )


@app.command()
def replay(
    model: Annotated[Path, typer.Argument(help="model file written by iakt learn")],
    out: Annotated[
        Path, typer.Option(help="REPLAY.mcap (simulated) or, with --open-loop, FILE.csv|FILE.mcap")
    ],
    stiffness: Annotated[float, typer.Option(help="translational stiffness k_c [N/m]")] = 4000.0,
    fixed_orientation: Annotated[
        bool,
        typer.Option("--fixed-orientation", help="hold the start orientation, maximally stiff"),
    ] = False,
    rate: Annotated[float, typer.Option(help="control rate [Hz], a divisor of 1000")] = 1000.0,
    task: Annotated[str, typer.Option(help="square | planing")] = "square",
    open_loop: Annotated[
        bool, typer.Option("--open-loop", help="write the model's own trajectory, no simulation")
    ] = False,
    seed: Annotated[int, typer.Option(help="random seed (sensor noise)")] = 0,
) -> None:
    """Reenact a learned DMP through the Cartesian impedance controller (or roll it out open loop)."""
    from iakt_cli.experiments import replay as rp

    if open_loop:
        info = rp.open_loop(model, out, " ".join(sys.argv))
        out_console.print(f"open-loop rollout: {info['samples']} samples, {info['duration']:.3f} s -> {out}")
        return
    info = rp.replay(model, out, stiffness, fixed_orientation, rate, task, seed, command=" ".join(sys.argv))
    t = Table(title="iakt replay")
    keys = ("duration", "tracking_rmse_mm", "tracking_max_mm", "template_mean_mm", "template_max_mm")
    for k in keys:
        t.add_column(k, justify="right")
    t.add_row(*(_fmt(info[k]) for k in keys))
    out_console.print(t)
    out_console.print(f"log: {info['out']}")


@app.command()
def evaluate(
    logs: Annotated[list[Path] | None, typer.Argument(help="logs: .mcap or .csv")] = None,
    template: Annotated[
        str,
        typer.Option(help="'square' (from the log's metadata), a file of x,y,z rows, or 'x,y,z;x,y,z;...'"),
    ] = "square",
    reference: Annotated[
        Path | None, typer.Option(help="demonstration to compare against (RMSE after DTW)")
    ] = None,
    group: Annotated[list[str] | None, typer.Option(help="NAME=GLOB; give two to compare them")] = None,
    paired: Annotated[
        bool | None,
        typer.Option(
            "--paired/--unpaired",
            help="force the pairing (default: from the logs' seed/participant)",
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="machine-readable result on stdout")] = False,
    csv: Annotated[Path | None, typer.Option(help="also write one row per log to this CSV")] = None,
    strict: Annotated[
        bool, typer.Option("--strict", help="refuse truncated MCAP logs instead of reading what they hold")
    ] = False,
) -> None:
    """The papers' metrics: template distance, RMSE after temporal alignment, group tests."""
    from iakt_cli.experiments import evaluate as ev

    with _reading(strict):
        res = ev.evaluate(list(logs or []), template, reference, group, paired)
    if csv is not None:
        ev.to_csv(res, csv)
    if as_json:
        print(ev.dumps(res))
        return
    t = Table(title="iakt evaluate — template distance [mm] (tip in contact)")
    for c in ("log", "mean", "sd", "max", "samples"):
        t.add_column(c, justify="right")
    for r in res["logs"]:
        d = r["template_distance_mm"]
        t.add_row(r["path"], _fmt(d["mean"]), _fmt(d["sd"]), _fmt(d["max"]), str(d["n"]))
    out_console.print(t)
    s = res["summary"]["template_distance_mm"]
    out_console.print(f"over {s['n']} log(s): {s['mean']:.2f} ± {s['sd']:.2f} mm")
    if reference is not None:
        r = Table(title=f"RMSE against {reference}")
        for c in ("log", "metric", "aligned (DTW)", "unaligned"):
            r.add_column(c, justify="right")
        for row in res["logs"]:
            for k, v in row["rmse"]["aligned"].items():
                r.add_row(
                    row["path"],
                    k,
                    f"{v:.4g}",
                    f"{row['rmse']['unaligned'].get(k, float('nan')):.4g}",
                )
        out_console.print(r)
    if "groups" in res:
        g = res["groups"]
        for n, v in g.items():
            if n != "test":
                out_console.print(f"group {n}: {v['mean']:.2f} ± {v['sd']:.2f} mm (n = {v['n']})")
        tt = g["test"]
        out_console.print(
            f"{tt['name']} ({'paired' if tt['paired'] else 'independent'}): "
            f"statistic {tt['statistic']:.3g}, p = {tt['p_value']:.3g}"
        )


def _reading(strict: bool) -> Any:
    """Log reading for one command: truncated MCAP logs refused, or read with a note on stderr."""
    from iakt_cli.recordings import read_policy

    return read_policy(strict, lambda note: print("note: " + note, file=sys.stderr))


@app.command()
def run(
    experiment: Annotated[Path, typer.Argument(help="experiment file (experiments/*.toml)")],
    workers: Annotated[int | None, typer.Option(help="local worker processes (default: CPU count)")] = None,
    out: Annotated[Path | None, typer.Option(help="output directory (default: runs/<name>)")] = None,
    scheduler: Annotated[
        str | None, typer.Option(help="Dask scheduler address (tcp://host:8786); needs the 'cluster' extra")
    ] = None,
    figures_only: Annotated[
        bool, typer.Option("--figures-only", help="only redo results.md/.csv and figures from the logs")
    ] = False,
) -> None:
    """Run an experiment file: independent runs in parallel (resumable), then results and figures."""
    from rich.markup import escape

    from iakt_cli.runner.run import RunEvent, RunsFailedError, run_experiment

    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.0f}/{task.total:.0f} runs"),
        TimeRemainingColumn(),
        console=err_console,
        transient=True,
    ) as prog:
        bar = None

        def on_event(ev: RunEvent) -> None:
            nonlocal bar
            if bar is None:
                bar = prog.add_task("runs", total=ev.total)
            what = ev.message if ev.status == "start" else f"{ev.run_id} {ev.status}"
            prog.update(bar, completed=ev.finished, description=what)
            if ev.status == "failed":
                prog.console.print(f"[red]run {ev.run_id} failed[/red]: {escape(ev.message)}", soft_wrap=True)

        report = run_experiment(experiment, out, workers, scheduler, figures_only, on_event)
    ran = len(report.outcomes)
    out_console.print(
        f"{report.experiment}: {report.total} run(s); {len(report.skipped)} already done, {ran} run now, "
        f"{len(report.failed)} failed; results in {report.results}",
        soft_wrap=True,
    )
    if report.failed:
        ids = ", ".join(o["run_id"] for o in report.failed)
        raise RunsFailedError(
            f"{len(report.failed)} of {report.total} run(s) failed: {ids} (see their run.log)"
        )


def _fail(message: str, code: int) -> None:
    """One line on stderr, then exit with ``code``."""
    print("error: " + " ".join(message.split()), file=sys.stderr)
    sys.exit(code)


def main(argv: list[str] | None = None) -> None:
    """Console entry point with the one-line error policy (exit 2 for usage errors)."""
    try:
        rv = app(args=argv, standalone_mode=False)
    except IaktError as exc:
        _fail(str(exc), exc.exit_code)
    except KeyboardInterrupt:
        _fail("interrupted; the logs written so far are kept", 130)
    except typer.Abort:
        _fail("aborted", 130)
    except typer.Exit as exc:
        sys.exit(exc.exit_code)
    except _ClickException as exc:
        _fail(exc.format_message(), exc.exit_code)
    except Exception as exc:  # a bug: still one line unless IAKT_DEBUG asks for the traceback
        if os.environ.get("IAKT_DEBUG"):
            raise
        _fail(
            f"internal error ({exc.__class__.__name__}: {exc}); rerun with IAKT_DEBUG=1 for a traceback",
            1,
        )
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
