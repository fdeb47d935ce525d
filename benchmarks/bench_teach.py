"""Real-time factor of a teach demonstration with logging vs bare ``mj_step`` on the same model.

Run: ``make bench`` (or ``.venv/bin/python benchmarks/bench_teach.py``).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from iakt_cli.config import load_teach_config
from iakt_cli.controller import ControllerConfig
from iakt_cli.experiments.teach import demo_metadata, run_demo
from iakt_cli.experiments.workcell import make_workcell
from iakt_cli.human.hand import SimulatedHand
from iakt_cli.human.profiles import EXPERT
from iakt_cli.tasks.square import SquareTask


def bench(mode: str = "vtd", repeats: int = 3) -> dict[str, float]:
    cfg = load_teach_config(None, {"mode": mode, "demos": 1, "seed": 0})
    cell = make_workcell(SquareTask(), EXPERT.hand_mass, "tool")
    rng = np.random.default_rng(0)
    hand = SimulatedHand(EXPERT, rng, cell.apparent_mass, 1e-3)
    ctrl_cfg = ControllerConfig(mode=mode)
    best = np.inf
    sim_t = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(repeats + 1):  # the first run warms up numba's cache
            plan = cell.task.plan(EXPERT, rng)
            md = demo_metadata(cfg, EXPERT, cell, 1, "bench")
            t0 = time.perf_counter()
            st, _ = run_demo(cell, hand, ctrl_cfg, plan, Path(tmp) / f"d{r}.mcap", md, cfg, rng, 1)
            wall = time.perf_counter() - t0
            if r > 0:
                best = min(best, wall)
                sim_t = st.duration
    m = cell.scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = cell.q_start
    n = int(round(sim_t / m.opt.timestep))
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    bare = time.perf_counter() - t0
    return {
        "sim_time_s": sim_t,
        "teach_wall_s": best,
        "teach_rtf": sim_t / best,
        "bare_wall_s": bare,
        "bare_rtf": sim_t / bare,
    }


def main() -> None:
    r = bench()
    print("teach demonstration (vtd, expert, logging to MCAP) vs bare mj_step, same model:")
    print(f"  simulated {r['sim_time_s']:.2f} s")
    print(f"  teach + logging : {r['teach_wall_s']:.3f} s wall -> {r['teach_rtf']:.1f}x real time")
    print(f"  bare mj_step    : {r['bare_wall_s']:.3f} s wall -> {r['bare_rtf']:.1f}x real time")
    print(
        f"  ratio teach/bare: {r['bare_rtf'] / r['teach_rtf']:.2f}x slower  (target: teach >= 40x real time)"
    )


if __name__ == "__main__":
    main()
