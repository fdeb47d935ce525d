"""MuJoCo's C functions callable from compiled (numba) code: the per-tick kernels call them
directly instead of going back through the Python bindings.

The library is the one the ``mujoco`` package loaded (same file, same process: one copy of
MuJoCo's state); each function is declared with its C signature (``mujoco.h``), so compiled
kernels that use them can be cached. :func:`pointers` gives the ``mjModel*`` and ``mjData*`` of
the bindings' objects; arrays are passed as ``arr.ctypes`` (C-contiguous float64 of the shapes
MuJoCo writes, e.g. ``(3, nv)`` for a Jacobian) and a NULL output as ``0``.
"""

from __future__ import annotations

import glob
import os
from typing import Any

import mujoco
from numba import types

from iakt_cli.compiled import link_local
from iakt_cli.errors import IaktError


def _library() -> str:
    here = os.path.dirname(mujoco.__file__)
    found = sorted(glob.glob(os.path.join(here, "libmujoco.so*")))
    found += sorted(glob.glob(os.path.join(here, "libmujoco*.dylib")))
    if not found:
        raise IaktError(f"the mujoco package at {here} has no libmujoco shared library")
    return found[0]


_NAMES = ("mj_step1", "mj_step2", "mj_step", "mj_jacSite", "mj_jacBodyCom", "mj_solveM")
if not link_local(_library(), _NAMES):
    raise IaktError(f"the MuJoCo library {_library()} lacks one of {', '.join(_NAMES)}")

_p = types.voidptr
# void mj_step1(const mjModel* m, mjData* d); mj_step2
mj_step1: Any = types.ExternalFunction("mj_step1", types.void(_p, _p))
mj_step2: Any = types.ExternalFunction("mj_step2", types.void(_p, _p))
# void mj_step(const mjModel* m, mjData* d)
mj_step: Any = types.ExternalFunction("mj_step", types.void(_p, _p))
# void mj_jacSite(const mjModel* m, const mjData* d, mjtNum* jacp, mjtNum* jacr, int site)
mj_jacSite: Any = types.ExternalFunction("mj_jacSite", types.void(_p, _p, _p, _p, types.intc))
# void mj_jacBodyCom(const mjModel* m, const mjData* d, mjtNum* jacp, mjtNum* jacr, int body)
mj_jacBodyCom: Any = types.ExternalFunction("mj_jacBodyCom", types.void(_p, _p, _p, _p, types.intc))
# void mj_solveM(const mjModel* m, mjData* d, mjtNum* x, const mjtNum* y, int n)
mj_solveM: Any = types.ExternalFunction("mj_solveM", types.void(_p, _p, _p, _p, types.intc))


def pointers(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """``(mjModel*, mjData*)`` of a model and its data."""
    return int(model._address), int(data._address)
