"""DMP fit + open-loop rollout: iakt side by side with movement_primitives on the same data.

An 8-D, 10 s demonstration at 1 kHz (positions, a unit quaternion, a force), 500 basis functions
per dimension, paper B's alpha_z = 2000, beta_z = alpha_z / 4, alpha_x = 1.1.

movement_primitives' ``DMP`` takes its ``execution_time`` as tau; the paper's gains (time constant
1 s) then read ``alpha_y = alpha_z T``, ``beta_y = beta_z T``. Its RK4 rollout is used (its Euler
rollout diverges at these gains). iakt uses tau = T with the same alpha_z (see dmp.py).

The quaternion DMP (Ude et al. 2014) of the same demonstration's orientation, open-loop rollout
only (fitting is vectorized numpy and unchanged), three ways in the same run:

- iakt's compiled rollout (numba);
- the plain numpy implementation the tests pin it to within 1e-12
  (``tests/test_dmp_quat.py::reference_rollout``, a plain rewrite of the numpy code the compiled
  kernel replaced);
- movement_primitives' quaternion rollout (``dmp_open_loop_quaternion``, the orientation half of
  ``CartesianDMP.open_loop``, its Cython step), fitted by ``CartesianDMP.imitate`` (untimed). Its
  equation has the same form with ``alpha_y = alpha_z``, ``beta_y = beta_z``, tau = T, and the
  same semi-implicit Euler step; its ``int_dt`` is set to iakt's sub-step, so both integrate the
  same number of steps. Its basis functions and regression differ, hence the RMSE printed beside.

Run: ``.venv/bin/python benchmarks/bench_dmp.py``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from iakt_cli.dmp import DMPParams, fit_dmp, rollout
from iakt_cli.dmp_quat import _sub_steps, fit_quat_dmp, rollout_quat
from iakt_cli.metrics import quat_angle

T, DT, NW = 10.0, 0.001, 500
ALPHA_Z = 2000.0


def demo() -> np.ndarray:
    t = np.arange(0.0, T + DT / 2, DT)
    s = t / T
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    pos = np.stack(
        [0.5 + 0.1 * np.sin(2 * np.pi * s), 0.1 * np.cos(2 * np.pi * s) * mj, 0.2 + 0.05 * mj],
        axis=1,
    )
    ang = 0.3 * np.sin(np.pi * s)
    quat = np.stack([np.cos(ang / 2), np.sin(ang / 2) * 0.6, np.sin(ang / 2) * 0.8, 0 * s], axis=1)
    fz = (10 * np.sin(np.pi * s) ** 2)[:, None]
    return np.hstack([pos, quat, fz])


def best_of(fn, k=3):
    best, out = np.inf, None
    for _ in range(k):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def positional() -> None:
    Y = demo()
    t = np.arange(len(Y)) * DT
    params = DMPParams(n_weights=NW, alpha_z=ALPHA_Z, alpha_x=1.1)
    fit_dmp([Y], DT, params)  # load compiled kernels
    t_fit, dmp = best_of(lambda: fit_dmp([Y], DT, params))
    t_roll, (_, Yr, _) = best_of(lambda: rollout(dmp))
    rmse_ours = np.sqrt(np.mean((Yr - Y) ** 2, axis=0))
    print(f"8-D, {T:.0f} s at {1 / DT:.0f} Hz, {NW} basis functions per dimension:")
    print(
        f"  iakt               fit {t_fit:.3f} s  rollout {t_roll:.3f} s  total {t_fit + t_roll:.3f} s"
        f"  RMSE pos {rmse_ours[:3].max() * 1e3:.4f} mm, quat {rmse_ours[3:7].max():.2e}, "
        f"f_z {rmse_ours[7]:.4f} N"
    )
    try:
        from movement_primitives.dmp import DMP
    except ImportError as exc:
        print(f"  movement_primitives not installed ({exc}); run `make bench`")
        return

    def mp_fit():
        m = DMP(
            n_dims=8,
            execution_time=T,
            dt=DT,
            n_weights_per_dim=NW,
            int_dt=DT,
            alpha_y=ALPHA_Z * T,
            beta_y=ALPHA_Z / 4 * T,
        )
        m.imitate(t, Y)
        return m

    t_mfit, m = best_of(mp_fit)
    t_mroll, (_, Ym) = best_of(lambda: m.open_loop(step_function="rk4"))
    k = min(len(Ym), len(Y))
    rmse_mp = np.sqrt(np.mean((Ym[:k] - Y[:k]) ** 2, axis=0))
    print(
        f"  movement_primitives fit {t_mfit:.3f} s  rollout {t_mroll:.3f} s  total {t_mfit + t_mroll:.3f} s"
        f"  RMSE pos {rmse_mp[:3].max() * 1e3:.4f} mm, quat {rmse_mp[3:7].max():.2e}, "
        f"f_z {rmse_mp[7]:.4f} N"
    )
    ratio = (t_mfit + t_mroll) / (t_fit + t_roll)
    print(
        f"  -> iakt is {ratio:.1f}x faster for fit + rollout (target >= 5x at no worse RMSE: "
        f"{'yes' if rmse_ours.max() <= rmse_mp.max() else 'no'})"
    )


def quaternion() -> None:
    Q = demo()[:, 3:7]
    params = DMPParams(n_weights=NW, alpha_z=ALPHA_Z, alpha_x=1.1)
    dmp = fit_quat_dmp([Q], DT, params)
    sub = _sub_steps(dmp, DT)
    rollout_quat(dmp)  # load the compiled kernel
    t_ours, (_, Qr) = best_of(lambda: rollout_quat(dmp), k=5)
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_dmp_quat import reference_rollout

    t_plain, Qp = best_of(lambda: reference_rollout(dmp, DT, dmp.tau, dmp.goal), k=2)
    rmse = lambda R: float(np.sqrt(np.mean(quat_angle(R[: len(Q)], Q[: len(R)]) ** 2)))  # noqa: E731
    print(
        f"Quaternion DMP open-loop rollout, {T:.0f} s at {1 / DT:.0f} Hz, {sub} sub-steps, "
        f"{NW} basis functions:"
    )
    print(f"  iakt compiled  {t_ours:.3f} s  RMSE {rmse(Qr):.2e} rad")
    print(
        f"  plain numpy    {t_plain:.3f} s  (max |difference| {np.abs(Qr - Qp).max():.1e}, bound 1e-12)"
        f"  -> compiled is {t_plain / t_ours:.0f}x faster"
    )
    try:
        from movement_primitives.dmp import CartesianDMP
        from movement_primitives.dmp._cartesian_dmp import dmp_open_loop_quaternion
    except ImportError as exc:
        print(f"  movement_primitives not installed ({exc}); run `make bench`")
        return
    m = CartesianDMP(
        execution_time=T, dt=DT, n_weights_per_dim=NW, int_dt=DT / sub, alpha_y=ALPHA_Z, beta_y=ALPHA_Z / 4
    )
    m.imitate(np.arange(len(Q)) * DT, np.hstack([np.zeros((len(Q), 3)), Q]))

    def mp_roll():
        return dmp_open_loop_quaternion(
            m.execution_time_,
            0.0,
            m.dt_,
            m.start_y[3:],
            m.goal_y[3:],
            m.alpha_y[3:],
            m.beta_y[3:],
            m.forcing_term_rot,
            int_dt=m.int_dt,
        )[1]

    t_mp, Qm = best_of(mp_roll, k=3)
    print(
        f"  movement_primitives (Cython step) {t_mp:.3f} s  RMSE {rmse(Qm):.2e} rad"
        f"  -> iakt is {t_mp / t_ours:.0f}x faster"
    )


def main() -> None:
    positional()
    quaternion()


if __name__ == "__main__":
    main()
