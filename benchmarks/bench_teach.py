"""Real-time factor of a teach demonstration with logging vs bare ``mj_step`` on the same model.

Run: ``make bench`` (or ``.venv/bin/python benchmarks/bench_teach.py``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import iakt_cli  # noqa: F401  # isort: skip  (first, as `iakt` imports it: numba's cache)
import numpy as np
from rtf import bare_step_seconds, report

from iakt_cli.config import LearnConfig, ReplayConfig, load_teach_config
from iakt_cli.controller import ControllerConfig
from iakt_cli.human.hand import SimulatedHand
from iakt_cli.human.profiles import EXPERT
from iakt_cli.procedures.teach import demo_metadata, run_demo
from iakt_cli.procedures.workcell import make_workcell
from iakt_cli.tasks.square import SquareTask


def bench(mode: str = "vtd", repeats: int = 3) -> dict[str, float]:
    cfg = load_teach_config(None, {"mode": mode, "demos": 1, "seed": 0})
    cell = make_workcell(SquareTask(), EXPERT.hand_mass, "tool")
    rng = np.random.default_rng(0)
    hand = SimulatedHand(EXPERT, rng, cell.apparent_mass, 1e-3)
    ctrl_cfg = ControllerConfig(mode=mode)
    best, best_cpu = np.inf, np.inf
    sim_t = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats + 1):  # the first run warms up numba's cache
            plan = cell.task.plan(EXPERT, rng)
            md = demo_metadata(cfg, EXPERT, cell, 1, "bench")
            t0, c0 = time.perf_counter(), time.process_time()
            st, _ = run_demo(cell, hand, ctrl_cfg, plan, Path(tmp) / f"d{r}.mcap", md, cfg, rng, 1)
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            if r > 0 and wall < best:
                best, best_cpu = wall, cpu
                sim_t = st.duration
    bare = bare_step_seconds(cell.scene.model, cell.q_start, sim_t)
    return {
        "sim_time_s": sim_t,
        "teach_wall_s": best,
        "teach_rtf": sim_t / best,
        "teach_cpu_s": best_cpu,
        "bare_wall_s": bare,
        "bare_rtf": sim_t / bare,
    }


def bench_replay(stiffness: float = 4000.0, repeats: int = 3) -> dict[str, float]:
    """A replay at ``stiffness`` of the DMP learned from one teach demonstration."""
    from iakt_cli.procedures.learn import learn_files
    from iakt_cli.procedures.replay import replay

    cfg = load_teach_config(None, {"mode": "vtd", "demos": 1, "seed": 0})
    cell = make_workcell(SquareTask(), EXPERT.hand_mass, "tool")
    rng = np.random.default_rng(0)
    hand = SimulatedHand(EXPERT, rng, cell.apparent_mass, 1e-3)
    with tempfile.TemporaryDirectory() as tmp:
        demo = Path(tmp) / "demo.mcap"
        run_demo(cell, hand, ControllerConfig(mode="vtd"), cell.task.plan(EXPERT, rng), demo,
                 demo_metadata(cfg, EXPERT, cell, 1, "bench"), cfg, rng, 1)  # fmt: skip
        model = Path(tmp) / "m.json"
        learn_files(LearnConfig((demo,), 1, False, 500, 2000.0, 1.1, "amplitude", "x,y,z"), model)
        best, best_cpu, sim_t = np.inf, np.inf, 0.0
        for r in range(repeats + 1):  # the first run warms up numba's cache
            t0, c0 = time.perf_counter(), time.process_time()
            info = replay(ReplayConfig(model, stiffness=stiffness), Path(tmp) / f"r{r}.mcap")
            wall, cpu = time.perf_counter() - t0, time.process_time() - c0
            if r > 0 and wall < best:
                best, best_cpu, sim_t = wall, cpu, info.duration
        rcell = make_workcell(SquareTask(), 0.0, "tool")
    return {
        "sim_time_s": sim_t,
        "wall_s": best,
        "cpu_s": best_cpu,
        "bare_wall_s": bare_step_seconds(rcell.scene.model, rcell.q_start, sim_t),
    }


def main() -> None:
    r = bench()
    report("teach demonstration (vtd, expert, logging to MCAP) vs bare mj_step, same model", "teach",
           r["sim_time_s"], r["teach_wall_s"], r["bare_wall_s"], cpu=r["teach_cpu_s"])  # fmt: skip
    r = bench_replay()
    report("replay at 4000 N/m (square, logging to MCAP) vs bare mj_step, same model", "replay",
           r["sim_time_s"], r["wall_s"], r["bare_wall_s"], cpu=r["cpu_s"])  # fmt: skip


if __name__ == "__main__":
    main()
