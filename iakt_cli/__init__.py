"""iakt — Incrementally Assisted Kinesthetic Teaching, reproduced in MuJoCo.

Notation used in every signature and docstring of this package
---------------------------------------------------------------
- ``n`` / ``n_steps``: number of samples of a trajectory; ``m``: samples of a second one.
- ``n_dims``: number of modelled dimensions (3 for positions, up to 8 for paper B's state
  ``(x, y, z, qw, qx, qy, qz, f_z)``).
- ``q, qd``: joint positions [rad] and velocities [rad/s], shape ``(7,)`` for the LWR4+.
- ``x``: tool-tip (TCP) position in the world frame [m], shape ``(3,)``; ``quat``: orientation as
  a unit quaternion ``(w, x, y, z)``.
- Wrenches are ``(6,)`` arrays ``(fx, fy, fz, tx, ty, tz)`` [N, Nm] in the world frame unless a
  docstring says otherwise; ``F_ext`` is the force exerted *on the tool* by everything below the
  F/T sensor (human hand when gripping the tool, paper, wood).
- Stiffness ``k_c``: ``(6,)`` [N/m, N/m, N/m, Nm/rad, Nm/rad, Nm/rad]; ``d_c``: normalized
  damping (damping ratio, KUKA's convention).
- Time ``t`` [s]; log time stamps are simulation time in integer nanoseconds.

Sources for every physical value are named next to the value (see ``robot/lwr4.py``,
``human/profiles.py``) and collected in ``docs/PARAMETERS.md``.
"""

import os as _os

# OpenBLAS (NumPy's and SciPy's each bundle one) keeps its worker threads spinning for 2^28 CPU
# cycles (~0.1 s of CPU, measured) after every call it ran on them, before they sleep. A
# simulation here calls BLAS only on tiny matrices, but a few calls before and during it take the
# threaded path (a replay: the model check's rollout, P @ w; SciPy's are kept on one thread,
# iakt_cli.robot.blas); each leaves a worker spinning on a core the simulation and the log's writer
# thread need (~0.1 s of CPU in a 0.35 s replay). 2^20 cycles (~0.3 ms) keep the workers awake
# between the back-to-back products of a DMP fit and let them sleep soon after. Only the waiting
# changes: the thread count, and with it every number, stays (one thread would round NumPy's
# large products differently, and change the learned models). OpenBLAS reads the variable when
# it is loaded, so this comes before anything imports NumPy or SciPy (``iakt``'s entry point
# imports this package first; a process that loaded NumPy before keeps its spinning). A value the
# user set is left alone.
_os.environ.setdefault("OPENBLAS_THREAD_TIMEOUT", "20")

from pathlib import Path as _Path  # noqa: E402

from iakt_cli import numba_cache as _numba_cache  # noqa: E402

__version__ = "0.1.0"

_numba_cache.use(_Path(__file__).parent)  # before any of the package's compiled functions
