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

from rtf import bare_step_seconds, report

from iakt_cli.config import ReplayConfig
from iakt_cli.experiments.planing import K_LIN, RATE, prepare_planing, run_planing
from iakt_cli.experiments.replay import replay
from iakt_cli.experiments.workcell import make_workcell
from iakt_cli.tasks.planing import PlaningTask

SEED = 1


def bench(strokes: int = 3, repeats: int = 3) -> dict[str, float]:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run"
        setup = prepare_planing("compliant", strokes, None, SEED, out)
        run_planing(setup, "bench_planing")
        model = out / "model.json"
        best, sim_t = float("inf"), 0.0
        for r in range(repeats + 1):  # the first run warms up numba's cache
            task = PlaningTask(seed=SEED, strokes=strokes)
            t0 = time.perf_counter()
            cfg = ReplayConfig(model, stiffness=K_LIN, rate=RATE, task="planing", seed=SEED)
            info = replay(cfg, Path(tmp) / f"r{r}.mcap", task=task)
            wall = time.perf_counter() - t0
            if r > 0:
                best = min(best, wall)
                sim_t = info.duration
    cell = make_workcell(PlaningTask(seed=SEED, strokes=strokes), 0.0, "tool")
    bare = bare_step_seconds(cell.scene.model, cell.q_start, sim_t)
    return {
        "sim_time_s": sim_t,
        "replay_wall_s": best,
        "replay_rtf": sim_t / best,
        "bare_wall_s": bare,
        "bare_rtf": sim_t / bare,
    }


def main() -> None:
    r = bench()
    report("planing reenactment (compliant, 500 Hz control, 1 kHz physics, logging to MCAP) vs bare mj_step",
           "reenactment", r["sim_time_s"], r["replay_wall_s"], r["bare_wall_s"])  # fmt: skip


if __name__ == "__main__":
    main()
