"""The DMP model file: versioned JSON holding every parameter, the weights, start/goal/amplitude
and where the model came from (inputs and their SHA-256).

Format ``iakt.dmp`` version 1::

    {"format": "iakt.dmp", "version": 1, "created_by": "iakt 0.1.0",
     "dims": ["x", "y", "z", ...],            # modelled dimensions, in column order
     "params": {"n_weights", "alpha_z", "beta_z", "alpha_x", "x0", "scaling", "width_factor"},
     "tau": s, "dt": s,
     "y0": [...], "goal": [...], "amplitude": [...], "yd0": [...],   # one value per dim
     "centres": [...], "widths": [...],                               # n_weights each
     "weights": [[...] * n_dims] * n_weights,
     "aligned": bool, "sources": [{"path": str, "sha256": str}], "template": [[x,y,z]*4] | null,
     "quaternion_dmp": {"weights": [[wx,wy,wz]*n_weights], "q0", "goal", "eta0", "tau", "dt",
                        "centres", "widths"}}        # only with --orientation quaternion
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli import __version__
from iakt_cli.dmp import DMP, DMPParams
from iakt_cli.dmp_quat import QuatDMP
from iakt_cli.errors import ModelFileError
from iakt_cli.logs import write_json_atomic

FORMAT = "iakt.dmp"
VERSION = 1


def sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def quat_block(q: QuatDMP) -> dict[str, Any]:
    """The ``quaternion_dmp`` block of a model file (Ude et al. 2014 orientation DMP)."""
    return {
        "weights": q.weights,
        "q0": q.q0,
        "goal": q.goal,
        "eta0": q.eta0,
        "tau": q.tau,
        "dt": q.dt,
        "centres": q.centres,
        "widths": q.widths,
    }


def load_quat_block(obj: dict[str, Any], dmp: DMP, path: Path) -> QuatDMP | None:
    blk = obj.get("quaternion_dmp")
    if blk is None:
        return None
    try:
        a = {
            k: np.asarray(blk[k], dtype=np.float64)
            for k in ("weights", "q0", "goal", "eta0", "centres", "widths")
        }
        q = QuatDMP(
            dmp.params,
            a["weights"],
            a["q0"],
            a["goal"],
            a["eta0"],
            float(blk["tau"]),
            float(blk["dt"]),
            a["centres"],
            a["widths"],
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{path}: malformed quaternion_dmp ({exc.__class__.__name__}: {exc})") from None
    nw = dmp.params.n_weights
    if q.weights.shape != (nw, 3) or q.q0.shape != (4,) or q.goal.shape != (4,):
        raise ModelFileError(f"{path}: quaternion_dmp has weights {q.weights.shape}, expected ({nw}, 3)")
    return q


def save_model(
    path: Path, dmp: DMP, sources: list[str], aligned: bool, extra: dict[str, Any] | None = None
) -> None:
    p = dmp.params
    obj: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "created_by": f"iakt {__version__}",
        "dims": list(dmp.dims),
        "params": {
            "n_weights": p.n_weights,
            "alpha_z": p.alpha_z,
            "beta_z": p.beta,
            "alpha_x": p.alpha_x,
            "x0": p.x0,
            "scaling": p.scaling,
            "width_factor": p.width_factor,
        },
        "tau": dmp.tau,
        "dt": dmp.dt,
        "y0": dmp.y0,
        "goal": dmp.goal,
        "amplitude": dmp.amplitude,
        "yd0": dmp.yd0,
        "centres": dmp.centres,
        "widths": dmp.widths,
        "weights": dmp.weights,
        "aligned": aligned,
        "sources": [{"path": s, "sha256": sha256(s)} for s in sources],
    }
    obj.update(extra or {})
    write_json_atomic(path, obj)


def load_model(path: str | Path) -> tuple[DMP, dict[str, Any]]:
    """Read and validate a model file; :class:`ModelFileError` names what is wrong."""
    p = Path(path)
    try:
        obj = json.loads(p.read_text())
    except FileNotFoundError:
        raise ModelFileError(f"{p}: no such model file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelFileError(f"{p}: not a JSON model file ({exc.__class__.__name__})") from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise ModelFileError(f"{p}: not an iakt DMP model (format must be {FORMAT!r})")
    if obj.get("version") != VERSION:
        raise ModelFileError(
            f"{p}: unknown model version {obj.get('version')!r}; this iakt reads version {VERSION}"
        )
    need = (
        "dims",
        "params",
        "tau",
        "dt",
        "y0",
        "goal",
        "amplitude",
        "centres",
        "widths",
        "weights",
    )
    missing = [k for k in need if k not in obj]
    if missing:
        raise ModelFileError(f"{p}: incomplete model, missing {', '.join(missing)}")
    try:
        pr = obj["params"]
        params = DMPParams(
            n_weights=int(pr["n_weights"]),
            alpha_z=float(pr["alpha_z"]),
            beta_z=float(pr["beta_z"]),
            alpha_x=float(pr["alpha_x"]),
            x0=float(pr["x0"]),
            scaling=str(pr["scaling"]),
            width_factor=float(pr.get("width_factor", 1.0)),
        )
        dims = tuple(str(d) for d in obj["dims"])
        nd, nw = len(dims), params.n_weights
        arr = {
            k: np.asarray(obj[k], dtype=np.float64)
            for k in ("y0", "goal", "amplitude", "centres", "widths", "weights")
        }
        yd0 = np.asarray(obj.get("yd0", np.zeros(nd)), dtype=np.float64)
        tau, dt = float(obj["tau"]), float(obj["dt"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelFileError(f"{p}: malformed model ({exc.__class__.__name__}: {exc})") from None
    shapes = {
        "y0": (nd,),
        "goal": (nd,),
        "amplitude": (nd,),
        "centres": (nw,),
        "widths": (nw,),
        "weights": (nw, nd),
    }
    for k, shp in shapes.items():
        if arr[k].shape != shp:
            raise ModelFileError(f"{p}: {k} has shape {arr[k].shape}, expected {shp}")
        if not np.all(np.isfinite(arr[k])):
            raise ModelFileError(f"{p}: {k} has non-finite values")
    if not (tau > 0 and dt > 0):
        raise ModelFileError(f"{p}: tau and dt must be positive, got tau={tau}, dt={dt}")
    if yd0.shape != (nd,):
        yd0 = np.zeros(nd)
    dmp = DMP(
        params,
        dims,
        arr["weights"],
        arr["y0"],
        arr["goal"],
        arr["amplitude"],
        tau,
        dt,
        arr["centres"],
        arr["widths"],
        yd0,
    )
    return dmp, obj
