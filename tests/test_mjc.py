"""MuJoCo's C functions called from compiled code (iakt_cli.robot.mjc) compute what the Python
bindings compute, on the same model and data."""

from __future__ import annotations

import mujoco
import numba
import numpy as np

from iakt_cli.procedures.workcell import make_workcell
from iakt_cli.robot import mjc
from iakt_cli.tasks.square import SquareTask


@numba.njit
def _jacobians(mp: int, dp: int, J: np.ndarray, Jh: np.ndarray, site: int, body: int) -> None:
    mjc.mj_jacSite(mp, dp, J.ctypes, J[3:].ctypes, site)
    mjc.mj_jacBodyCom(mp, dp, Jh.ctypes, 0, body)


@numba.njit
def _steps(mp: int, dp: int, n: int) -> None:
    for _ in range(n):
        mjc.mj_step1(mp, dp)
        mjc.mj_step2(mp, dp)


def test_compiled_jacobians_and_steps_equal_the_bindings() -> None:
    cell = make_workcell(SquareTask(), 1.5, "tool")
    m = cell.scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = cell.q_start + 0.1
    d.qvel[:] = np.linspace(-0.3, 0.3, m.nv)
    mujoco.mj_forward(m, d)
    J, Jh = np.zeros((6, m.nv)), np.zeros((3, m.nv))
    _jacobians(*mjc.pointers(m, d), J, Jh, cell.tcp, cell.hand_body)
    Jp, Jr, Jb = np.zeros((3, m.nv)), np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, Jp, Jr, cell.tcp)
    mujoco.mj_jacBodyCom(m, d, Jb, None, cell.hand_body)
    assert np.array_equal(J, np.vstack([Jp, Jr])) and np.abs(J).max() > 0.1
    assert np.array_equal(Jh, Jb)
    # 50 split steps from compiled code = 50 of the bindings' mj_step (the same state, exactly)
    d2 = mujoco.MjData(m)
    d2.qpos[:], d2.qvel[:] = d.qpos, d.qvel
    _steps(*mjc.pointers(m, d), 50)
    for _ in range(50):
        mujoco.mj_step(m, d2)
    assert d.time == d2.time and np.array_equal(d.qpos, d2.qpos) and np.array_equal(d.qvel, d2.qvel)
    assert not np.array_equal(d.qpos, cell.q_start + 0.1)  # it moved
