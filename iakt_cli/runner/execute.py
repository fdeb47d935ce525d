"""One run in its own directory: ``config.json`` first, then the steps' logs, then a marker.

Directory ``OUT/runs/<run id>/``::

    config.json           the run's full config (written before anything else)
    run.log               one line per step started / finished, the error if any
    <condition>/<step>... each step's output (a directory, NAME.json or NAME.mcap)
    done.json             written last, atomically: the run finished (config, step summaries)
    failed.json           instead of done.json when a step raised (status, message)

A directory without ``done.json`` is an interrupted or failed run: it is cleared and redone.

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

import json
import shutil
import time
import traceback
from dataclasses import replace
from pathlib import Path
from typing import Any

from iakt_cli.atomic import write_json_atomic
from iakt_cli.errors import IaktError
from iakt_cli.runner.params import resolve_ref
from iakt_cli.runner.procedures import PERSON_KINDS, REGISTRY, RunContext, output_path

CONFIG, DONE, FAILED, LOG = "config.json", "done.json", "failed.json", "run.log"
FILE_KINDS = ("input", "inputs", "step")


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


def execute_run(job: dict[str, Any]) -> dict[str, Any]:
    """Run ``job = {"run_id", "dir", "config"}`` from scratch; returns the outcome
    ``{"run_id", "status": "complete" | "failed", "message", "seconds"}``."""
    d = Path(job["dir"])
    config = job["config"]
    t0 = time.perf_counter()
    stop = job.get("stop")
    if stop is not None and Path(stop).exists():  # the runner was interrupted: start nothing new
        return {"run_id": job["run_id"], "status": "not started", "message": "the runner was interrupted",
                "seconds": 0.0}  # fmt: skip
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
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
            if isinstance(exc, IaktError):
                msg = f"{where}: {' '.join(str(exc).split())}"
            else:
                msg = f"{where}: internal error {exc.__class__.__name__}: {' '.join(str(exc).split())}"
                log.write(traceback.format_exc())
            _note(log, "failed: " + msg)
            secs = time.perf_counter() - t0
            write_json_atomic(d / FAILED, {"status": "failed", "message": msg, "seconds": secs})
            return {"run_id": job["run_id"], "status": "failed", "message": msg, "seconds": secs}
        secs = time.perf_counter() - t0
        _note(log, f"complete in {secs:.1f} s")
    write_json_atomic(d / DONE, {"status": "complete", "config": config, "steps": summaries, "seconds": secs})
    return {"run_id": job["run_id"], "status": "complete", "message": "", "seconds": secs}
