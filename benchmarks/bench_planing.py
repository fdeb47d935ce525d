"""Real-time factor of a planing reenactment at 500 Hz (paper B) vs bare ``mj_step`` on the same
model.

The demonstration and the model come from one ``iakt planing --condition compliant`` run (not
timed); then the compliant reenactment (cutting model, chip tendon, coupling, hybrid z force,
logging to MCAP) is timed, best of ``repeats`` after a warm-up run.

Run: ``make bench`` (or ``.venv/bin/python benchmarks/bench_planing.py``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import iakt_cli  # noqa: F401  # isort: skip  (before NumPy, as `iakt` imports it: OpenBLAS's settings)
from rtf import bare_step_seconds, report

from iakt_cli.config import PlaningConfig, ReplayConfig
from iakt_cli.contract import META_STATUS
from iakt_cli.errors import RunFailed, SimulationFault
from iakt_cli.experiments.planing import K_LIN, RATE, run_planing
from iakt_cli.experiments.replay import replay
from iakt_cli.experiments.workcell import make_workcell
from iakt_cli.tasks.planing import PlaningTask

SEED = 1


def _stopped_at(log: Path) -> float:
    """The simulated time [s] a stopped run's log records in its ``iakt.status``."""
    from mcap.reader import make_reader

    with open(log, "rb") as fh:
        for rec in make_reader(fh).iter_metadata():
            if rec.name == META_STATUS:
                return float(rec.metadata["t"])
    raise RuntimeError(f"{log}: no iakt.status record")


def bench(strokes: int = 3, repeats: int = 3) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        try:
            run_planing(PlaningConfig("compliant", strokes, seed=SEED), out, "bench_planing")
        except (SimulationFault, RunFailed):  # a reenactment that stops: the model is written
            pass
        model = out / "model.json"
        best, sim_t = float("inf"), 0.0
        stopped = ""
        for r in range(repeats + 1):  # the first run warms up numba's cache
            task = PlaningTask(seed=SEED, strokes=strokes)
            t0 = time.perf_counter()
            try:
                cfg = ReplayConfig(model, stiffness=K_LIN, rate=RATE, task="planing", seed=SEED)
                t_run = replay(cfg, Path(tmp) / f"r{r}.mcap", task=task).duration
            except (SimulationFault, RunFailed) as exc:  # timed up to where it stopped
                t_run = _stopped_at(Path(tmp) / f"r{r}.incomplete.mcap")
                stopped = str(exc).split(";")[0]
            wall = time.perf_counter() - t0
            if r > 0:
                best = min(best, wall)
                sim_t = t_run
    cell = make_workcell(PlaningTask(seed=SEED, strokes=strokes), 0.0, "tool")
    bare = bare_step_seconds(cell.scene.model, cell.q_start, sim_t)
    return {
        "stopped": stopped,
        "sim_time_s": sim_t,
        "replay_wall_s": best,
        "replay_rtf": sim_t / best,
        "bare_wall_s": bare,
        "bare_rtf": sim_t / bare,
    }


def main() -> None:
    r = bench()
    if r["stopped"]:
        print(f"note: the reenactment stopped ({r['stopped']}); timed up to there")
    report("planing reenactment (compliant, 500 Hz control, 1 kHz physics, logging to MCAP) vs bare mj_step",
           "reenactment", r["sim_time_s"], r["replay_wall_s"], r["bare_wall_s"])  # fmt: skip


if __name__ == "__main__":
    main()
