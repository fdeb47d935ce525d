"""Real-time factors side by side: a procedure's best wall time against bare ``mj_step`` on the
same model for the same simulated time (shared by bench_teach and bench_planing)."""

from __future__ import annotations

import time

import mujoco
import numpy as np


def bare_step_seconds(model: mujoco.MjModel, q0: np.ndarray, sim_t: float) -> float:
    """Wall time [s] of ``sim_t`` simulated seconds of plain ``mj_step`` from ``q0``."""
    d = mujoco.MjData(model)
    d.qpos[:] = q0
    n = int(round(sim_t / model.opt.timestep))
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(model, d)
    return time.perf_counter() - t0


def states_step_seconds(model: mujoco.MjModel, states: list[tuple[np.ndarray, float]], n_sub: int) -> float:
    """Wall time [s] of ``n_sub`` plain ``mj_step`` calls from each recorded state (``states``:
    MuJoCo's integration state, ``mj_getState``'s ``mjSTATE_INTEGRATION``, with the chip
    tendon's friction of that tick): the physics of a run through its own states, contacts
    included, without anything of the run's own per-tick work (only the ``mj_step`` calls are
    timed)."""
    d = mujoco.MjData(model)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    chip = model.tendon("chip").id if model.ntendon else -1
    total = 0.0
    for state, friction in states:
        mujoco.mj_setState(model, d, state, spec)
        if chip >= 0:
            model.tendon_frictionloss[chip] = friction
        t0 = time.perf_counter()
        for _ in range(n_sub):
            mujoco.mj_step(model, d)
        total += time.perf_counter() - t0
    return total


def report(
    title: str,
    label: str,
    sim_t: float,
    wall: float,
    bare: float,
    target: float | None = 40.0,
    cpu: float | None = None,
    bare_label: str = "bare mj_step",
    also: tuple[str, float] | None = None,
) -> None:
    """Print the procedure's and bare mj_step's real-time factors and their ratio; ``cpu``: the
    procedure's CPU time [s] over its threads (the log's writer thread runs on a second core);
    ``also``: a second peer (its label and wall time [s]), printed after the first."""
    print(f"{title}:")
    print(f"  simulated {sim_t:.2f} s")
    cpu_text = "" if cpu is None else f" ({cpu:.3f} s CPU over its threads -> {sim_t / cpu:.1f}x)"
    print(f"  {label:<16}: {wall:.3f} s wall -> {sim_t / wall:.1f}x real time{cpu_text}")
    print(f"  {bare_label:<16}: {bare:.3f} s wall -> {sim_t / bare:.1f}x real time")
    if also is not None:
        print(f"  {also[0]:<16}: {also[1]:.3f} s wall -> {sim_t / also[1]:.1f}x real time")
    goal = f"  (target: >= {target:g}x real time)" if target else ""
    print(f"  ratio {label}/bare: {_ratio(wall, bare)}{goal}")
    if also is not None:
        print(f"  ratio {label}/{also[0]}: {_ratio(wall, also[1])}")


def _ratio(wall: float, peer: float) -> str:
    """``wall`` against a peer's wall time, as 'N.NNx slower' or 'N.NNx faster'."""
    return f"{wall / peer:.2f}x slower" if wall >= peer else f"{peer / wall:.2f}x faster"
