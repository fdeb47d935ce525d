"""MuJoCo's C functions callable from compiled (numba) code: the per-tick kernels call them
directly instead of going back through the Python bindings.

The library is the one the ``mujoco`` package loaded (same file, same process: one copy of
MuJoCo's state); each function is declared with its C signature (``mujoco.h``), so compiled
kernels that use them can be cached. :func:`pointers` gives the ``mjModel*`` and ``mjData*`` of
the bindings' objects; arrays are passed as ``arr.ctypes`` (C-contiguous float64 of the shapes
MuJoCo writes, e.g. ``(3, nv)`` for a Jacobian) and a NULL output as ``0``.

What a kernel reads of ``mjData`` beyond arrays the bindings hand over once (the contacts and
the constraint rows, which MuJoCo places anew in its arena every step) it finds through the
structs' layout: :func:`data_layout`, from the declarations the ``mujoco`` package ships
(``mujoco.introspect``), checked against the bindings' own view of a small model in contact.
"""

from __future__ import annotations

import ctypes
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


_NAMES = (
    "mj_step1", "mj_step2", "mj_step", "mj_jacSite", "mj_jacBodyCom", "mj_solveM", "mj_jac",
    "mj_contactForce", "mju_quat2Mat",
)  # fmt: skip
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


# void mj_jac(const mjModel* m, const mjData* d, mjtNum* jacp, mjtNum* jacr, const mjtNum point[3],
#             int body)
mj_jac: Any = types.ExternalFunction("mj_jac", types.void(_p, _p, _p, _p, _p, types.intc))
# void mj_contactForce(const mjModel* m, const mjData* d, int id, mjtNum result[6])
mj_contactForce: Any = types.ExternalFunction("mj_contactForce", types.void(_p, _p, types.intc, _p))
# void mju_quat2Mat(mjtNum res[9], const mjtNum quat[4])
mju_quat2Mat: Any = types.ExternalFunction("mju_quat2Mat", types.void(_p, _p))


def pointers(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """``(mjModel*, mjData*)`` of a model and its data."""
    return int(model._address), int(data._address)


# --- the layout of mjData and mjContact -----------------------------------------------------
_SCALARS = {
    "mjtNum": ctypes.c_double, "double": ctypes.c_double, "float": ctypes.c_float,
    "int": ctypes.c_int, "mjtSize": ctypes.c_uint64, "size_t": ctypes.c_size_t,
    "uintptr_t": ctypes.c_size_t, "uint64_t": ctypes.c_uint64, "int64_t": ctypes.c_int64,
    "uint8_t": ctypes.c_uint8, "mjtBool": ctypes.c_ubyte, "mjtByte": ctypes.c_ubyte,
    "char": ctypes.c_char, "unsigned char": ctypes.c_ubyte,
}  # fmt: skip
#: the fields :func:`data_layout` gives, by name: mjData's, then mjContact's
DATA_FIELDS = ("ncon", "nefc", "contact", "efc_type", "efc_id", "efc_force")
CONTACT_FIELDS = ("geom", "pos", "frame")


def _ctype(t: Any, structs: dict[str, Any], made: dict[str, Any]) -> Any:
    from mujoco.introspect import ast_nodes as ast

    if isinstance(t, ast.PointerType):
        return ctypes.c_void_p
    if isinstance(t, ast.ArrayType):
        c = _ctype(t.inner_type, structs, made)
        for n in reversed(t.extents):
            c = c * n
        return c
    if isinstance(t, ast.ValueType):
        if t.name in _SCALARS:
            return _SCALARS[t.name]
        if t.name in structs:
            return _struct(t.name, structs, made)
        if t.name.startswith("mjt"):  # an enum
            return ctypes.c_int
    raise TypeError(f"no C type for {t!r}")


def _struct(name: str, structs: dict[str, Any], made: dict[str, Any]) -> Any:
    if name not in made:
        fields = [(f.name, _ctype(f.type, structs, made)) for f in structs[name].fields]
        made[name] = type(name, (ctypes.Structure,), {"_fields_": fields})
    return made[name]


_LAYOUT: list[Any] = []


def data_layout() -> Any:
    """``int64 (10,)``: the byte offsets in ``mjData`` of :data:`DATA_FIELDS`, ``sizeof
    (mjContact)`` and the offsets in ``mjContact`` of :data:`CONTACT_FIELDS`; None where the
    package's declarations are missing or disagree with the library (then no kernel reads
    them). Checked once on a box resting on a plane against the bindings' arrays."""
    if _LAYOUT:
        return _LAYOUT[0]
    import numpy as np

    found = None
    try:
        from mujoco.introspect import structs

        made: dict[str, Any] = {}
        D = _struct("mjData", structs.STRUCTS, made)
        C = _struct("mjContact", structs.STRUCTS, made)
        m = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><geom type="plane" size="1 1 0.1"/><body pos="0 0 0.09">'
            '<freejoint/><geom type="box" size="0.1 0.1 0.1"/></body></worldbody></mujoco>'
        )
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        raw = D.from_address(d._address)
        con = d.contact
        ok = (
            d.ncon > 0 and d.nefc > 0 and raw.ncon == d.ncon and raw.nefc == d.nefc
            and raw.efc_type == d.efc_type.ctypes.data and raw.efc_id == d.efc_id.ctypes.data
            and raw.efc_force == d.efc_force.ctypes.data and raw.qpos == d.qpos.ctypes.data
            and con.pos.strides[0] == ctypes.sizeof(C)
            and con.geom.ctypes.data == raw.contact + C.geom.offset
            and con.pos.ctypes.data == raw.contact + C.pos.offset
            and con.frame.ctypes.data == raw.contact + C.frame.offset
        )  # fmt: skip
        if ok:
            found = np.array(
                [getattr(D, f).offset for f in DATA_FIELDS]
                + [ctypes.sizeof(C)]
                + [getattr(C, f).offset for f in CONTACT_FIELDS],
                dtype=np.int64,
            )
    except Exception:  # noqa: BLE001 - no declarations, or ones this library does not match
        found = None
    _LAYOUT.append(found)
    return found
