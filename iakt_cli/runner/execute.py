"""One run in its own directory: ``config.json`` first, then the steps' logs, then a marker.

Directory ``OUT/runs/<run id>/``::

    config.json           the run's full config (written before anything else)
    run.log               one line per step started / finished, the error if any
    <condition>/<step>... each step's output (a directory, NAME.json or NAME.mcap)
    done.json             written last, atomically: the run finished (config, step summaries)
    failed.json           instead of done.json when a step raised (status, message)

A directory without ``done.json`` is an interrupted or failed run: it is cleared and redone.
While a run executes, its directory is locked by the process writing it (``.iakt.lock``, an
``flock`` holding "pid P on HOST", wherever the run executes): a runner finding it held refuses
to clear it (:func:`refuse_runs_being_written`), and the runner waits for those locks after an
interrupt (nothing writes a directory once its lock is free). The kernel drops the lock of a
killed process.

A run is stopped at its next control tick (:func:`iakt_cli.signals.request_stop`) when the
runner's stop file appears (it was interrupted; the file names the signal) or ``stop_also``
says why (its local runner ended, its Dask task was cancelled): its logs are closed as
``.incomplete.mcap``, ``run.log`` says so, and no marker is written (a rerun redoes it).

A run is one person's session. When it holds more than one teaching step (kinds
:data:`~iakt_cli.runner.procedures.PERSON_KINDS`: repeated trials, warm-ups, the cases of a
within-subject study) they are a series of trials by the same person: teaching step k is trial k
(its own random stream, the person unchanged) and starts from the internal model of the tool's
inertia that trial k - 1 ended with (``internal_model_kg`` in its ``summary.json``), so what the
person learned carries over, in the run's order of conditions.
:func:`execute_run` is what a local worker process or a Dask worker calls; it takes and
returns plain dicts and never raises for a failing step (the outcome says so).
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shutil
import socket
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

from iakt_cli import outdir, signals
from iakt_cli.atomic import write_json_atomic
from iakt_cli.errors import IaktError, Interrupted, OutputPathError, resource_error
from iakt_cli.runner.params import resolve_ref
from iakt_cli.runner.procedures import PERSON_KINDS, REGISTRY, RunContext, output_path

CONFIG, DONE, FAILED, LOG = "config.json", "done.json", "failed.json", "run.log"
RUN_LOCK = outdir.LOCK_NAME  # in the run's directory, held by the process writing it
FILE_KINDS = ("input", "inputs", "step")
STOP_POLL_S = 0.1  # [s] how often a run under way looks for a reason to stop
LOCK_WAIT_S = 2.0  # [s] a run waits for its directory's lock (a runner's test takes it for an instant)
Why = Callable[[], str | None]  # a reason for the run to stop ("SIGTERM", "cancelled"), or None


def run_dir(out: Path, run_id: str) -> Path:
    return out / "runs" / run_id


def normalised(config: dict[str, Any]) -> Any:
    """The config as it reads back from JSON (tuples become lists)."""
    return json.loads(json.dumps(config))


def read_done(d: Path) -> dict[str, Any] | None:
    """The done marker of run directory ``d``, or None if the run did not finish."""
    try:
        done = json.loads((d / DONE).read_text())
    except (FileNotFoundError, NotADirectoryError, json.JSONDecodeError):
        return None
    return done if isinstance(done, dict) and done.get("status") == "complete" else None


def is_done(d: Path, config: dict[str, Any]) -> bool:
    """Finished, and with this very config (a changed experiment file redoes the run)."""
    done = read_done(d)
    return done is not None and done.get("config") == normalised(config)


def _resolve(kind: str, params: dict[str, Any], outputs: dict[str, Path]) -> dict[str, Any]:
    spec = REGISTRY[kind].params
    return {k: resolve_ref(v, outputs) if spec[k].kind in FILE_KINDS else v for k, v in params.items()}


def _note(log: Any, text: str) -> None:
    log.write(f"{time.strftime('%Y-%m-%dT%H:%M:%S')} {text}\n")
    log.flush()


@functools.cache
def package_version() -> dict[str, str]:
    """This process's iakt_cli: its version and the digest of its sources (the numba cache's
    name: :func:`iakt_cli.numba_cache.sources_digest`), which a Dask worker must share."""
    import iakt_cli
    from iakt_cli.numba_cache import sources_digest

    return {"version": iakt_cli.__version__, "sources": sources_digest(Path(iakt_cli.__file__).parent)}


def writer_of(d: Path) -> str | None:
    """Who is writing run directory ``d`` now ("pid P on HOST"), or None."""
    return outdir.lock_holder(d / RUN_LOCK)


def refuse_runs_being_written(dirs: Iterable[Path]) -> None:
    """Refuse (one line) to run into a run directory another process still writes: a run an
    earlier runner left going (killed, or interrupted while a Dask worker had not stopped it)."""
    for d in dirs:
        if (who := writer_of(d)) is not None:
            raise OutputPathError(
                f"{d} is being written by {who}, a run an earlier runner left going; "
                "wait for it to end (or stop it), then rerun"
            )


def _holder() -> str:
    return f"pid {os.getpid()} on {socket.gethostname()}"


def why_stop(stop: str | None, also: Why | None = None) -> str | None:
    """Why a run should stop: the signal the runner's stop file names, or ``also()``'s reason."""
    if stop is not None:
        try:
            return Path(stop).read_text().strip() or "stopped"
        except OSError:  # no stop file: the runner was not interrupted
            pass
    return also() if also is not None else None


@contextlib.contextmanager
def _stop_watch(stop: str | None, also: Why | None) -> Iterator[None]:
    """For the ``with`` block, a thread that looks every ``STOP_POLL_S`` for a reason to stop
    (:func:`why_stop`) and asks this thread's run to stop at its next tick."""
    me, ended = threading.get_ident(), threading.Event()

    def watch() -> None:
        while not ended.wait(STOP_POLL_S):
            if (why := why_stop(stop, also)) is not None:
                signals.request_stop(me, why)
                return

    t = threading.Thread(target=watch, name="iakt-stop-watch", daemon=True)
    t.start()
    try:
        yield
    finally:
        ended.set()
        t.join()
        signals.forget_request(me)  # a request after the last check: the run had finished


def _outcome(job: dict[str, Any], status: str, message: str, t0: float) -> dict[str, Any]:
    """What :func:`execute_run` returns: the run, its status and message, its seconds since ``t0``."""
    secs = time.perf_counter() - t0
    return {"run_id": job["run_id"], "status": status, "message": message, "seconds": secs}


def _clear(d: Path) -> None:
    """Remove what an earlier, unfinished run left in ``d`` (its lock aside)."""
    for p in d.iterdir():
        if p.name == RUN_LOCK:
            continue
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p)
        else:
            p.unlink()


def execute_run(job: dict[str, Any], stop_also: Why | None = None) -> dict[str, Any]:
    """Run ``job = {"run_id", "dir", "config", "stop"}`` from scratch in its locked directory;
    returns the outcome ``{"run_id", "status": "complete" | "failed" | "interrupted" | "not
    started", "message", "seconds"}`` (module docstring; ``stop``: the runner's stop file)."""
    d = Path(job["dir"])
    t0 = time.perf_counter()
    stop = job.get("stop")
    if (why := why_stop(stop, stop_also)) is not None:  # the runner was interrupted: start nothing
        return _outcome(job, "not started", f"the runner was interrupted ({why})", t0)
    made = not d.exists()
    d.mkdir(parents=True, exist_ok=True)
    try:
        with outdir.hold_lock(d / RUN_LOCK, _holder(), wait=LOCK_WAIT_S):
            # again, now that the directory is ours: a runner that wrote its stop file before this
            # lock was taken and found the directory free is told by the file (it exits then)
            if (why := why_stop(stop, stop_also)) is not None:
                return _outcome(job, "not started", f"the runner was interrupted ({why})", t0)
            _clear(d)
            made = False
            with _stop_watch(stop, stop_also):
                return _execute(job, d, t0)
    except outdir.LockHeld:
        return _outcome(job, "failed", f"{d} is being written by {writer_of(d) or 'another process'}", t0)
    finally:
        if made:  # created for a run that did not start: nothing of it is left
            with contextlib.suppress(OSError):
                d.rmdir()


def _execute(job: dict[str, Any], d: Path, t0: float) -> dict[str, Any]:
    """The steps of ``job`` into the cleared directory ``d`` (:func:`execute_run`)."""
    config = job["config"]
    write_json_atomic(d / CONFIG, config)
    base_ctx = RunContext.of_run(config)
    series = sum(s["kind"] in PERSON_KINDS for s in config["steps"]) > 1
    trial, model = 0, None  # the person's trial count and internal model [kg] so far
    outputs: dict[str, dict[str, Path]] = {}
    summaries: dict[str, Any] = {}
    with open(d / LOG, "w") as log:
        step: dict[str, Any] = {}
        try:
            for step in config["steps"]:
                signals.check()  # asked to stop during the last step's wrap-up: start no other
                proc = REGISTRY[step["kind"]]
                base = d / step["condition"]
                base.mkdir(exist_ok=True)
                mine = outputs.setdefault(step["condition"], {})
                out = output_path(proc, base, step["name"])
                _note(log, f"step {step['condition']}/{step['name']} ({step['kind']}) started")
                s0 = time.perf_counter()
                ctx = base_ctx
                if series and step["kind"] in PERSON_KINDS:
                    trial += 1
                    ctx = replace(base_ctx, trial=trial, internal_model_kg=model)
                res = proc.run(_resolve(step["kind"], step["params"], mine), out, ctx)
                if step["kind"] in PERSON_KINDS:
                    model = res["internal_model_kg"]["end"]
                summaries[f"{step['condition']}/{step['name']}"] = res
                mine[step["name"]] = out
                _note(
                    log,
                    f"step {step['condition']}/{step['name']} finished in {time.perf_counter() - s0:.1f} s",
                )
        except Exception as exc:
            where = f"step {step.get('condition')}/{step.get('name')} ({step.get('kind')})"
            if isinstance(exc, Interrupted):  # asked to stop: the step closed its logs as .incomplete
                msg = f"{where}: interrupted ({exc.signal_name}); a rerun redoes the run"
                _note(log, msg)
                return _outcome(job, "interrupted", msg, t0)
            fault = resource_error(exc)  # the system's limit (no space, ...), named as the CLI does
            if fault is not None:
                msg = f"{where}: {'; '.join([str(fault), *getattr(exc, '__notes__', [])])}"
            elif isinstance(exc, IaktError):
                msg = f"{where}: {' '.join(str(exc).split())}"
            else:
                msg = f"{where}: internal error {exc.__class__.__name__}: {' '.join(str(exc).split())}"
                log.write(traceback.format_exc())
            _note(log, "failed: " + msg)
            res = {**_outcome(job, "failed", msg, t0), "resource": fault is not None}
            write_json_atomic(d / FAILED, {"status": "failed", "message": msg, "seconds": res["seconds"]})
            return res
        res = _outcome(job, "complete", "", t0)
        _note(log, f"complete in {res['seconds']:.1f} s")
    write_json_atomic(d / DONE, {"status": "complete", "config": config, "steps": summaries,
                                 "seconds": res["seconds"]})  # fmt: skip
    return res
