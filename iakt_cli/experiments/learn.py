"""``iakt learn``: a DMP from the last K (aligned) demonstrations.

Which demonstrations: the last ``K`` in the order given (``--last K``, default 3: paper A's
retention rule), or every one (``--last 0`` or ``--last all``). The result names the files used.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.dmp import DMPParams, fit_dmp
from iakt_cli.dmp_quat import continuous, fit_quat_dmp
from iakt_cli.errors import InvalidChoiceError, ShapeError, UsageError
from iakt_cli.experiments.align import align_demos, load_demos
from iakt_cli.model_file import ALPHA_X_MAX, ALPHA_X_MIN, ALPHA_Z_MAX, check_dims, quat_block, save_model
from iakt_cli.recordings import Demo

ALL_DIMS = ("x", "y", "z", "qw", "qx", "qy", "qz", "fz")


def uniform(d: Demo) -> tuple[float, np.ndarray]:
    """Sampling step and values on a uniform time grid (linear resampling if needed)."""
    dts = np.diff(d.t)
    dt = float(np.median(dts))
    if np.allclose(dts, dt, rtol=1e-3, atol=1e-9):
        return dt, d.values
    tg = np.arange(d.t[0], d.t[-1] + 0.5 * dt, dt)
    return dt, np.column_stack([np.interp(tg, d.t, d.values[:, j]) for j in range(d.values.shape[1])])


def select_dims(demo: Demo, dims: str) -> list[str]:
    if dims == "auto":
        return [c for c in ALL_DIMS if c in demo.columns]
    want = [s.strip() for s in dims.split(",") if s.strip()]
    check_dims(want, f"--dims {dims!r}")
    for w in want:
        if w not in ALL_DIMS:
            raise InvalidChoiceError("dimension", w, ALL_DIMS)
        if w not in demo.columns:
            raise UsageError(f"{demo.path}: has no column {w!r} for dimension {w}")
    return want


ORIENTATIONS = ("components", "quaternion")
RETAIN_DEFAULT = 3  # paper A: the last three demonstrations feed the model


def parse_last(text: str | int | None) -> int | None:
    """``--last``: a count ``K >= 1``, or ``0`` / ``'all'`` for every demonstration (``None``)."""
    if text is None:
        return None
    s = str(text).strip().lower()
    if s == "all":
        return None
    try:
        k = int(s)
    except ValueError:
        raise UsageError(f"--last must be a count >= 0 or 'all', got {text!r}") from None
    if k < 0:
        raise UsageError(f"--last must be a count >= 0 or 'all', got {k}")
    return None if k == 0 else k


def selection_rule(last: int | None, n_given: int) -> str:
    """Why these demonstrations, in words (printed by the CLI)."""
    if last is None:
        return f"all {n_given} given (--last all)"
    if last >= n_given:
        return f"all {n_given} given (--last {last} keeps up to {last})"
    why = ", paper A's retention" if last == RETAIN_DEFAULT else ""
    return f"the last {last} of {n_given} in the order given (--last {last}{why}; --last all for every one)"


def learn_files(
    paths: list[Path],
    out: Path,
    last: int | str | None,
    aligned: bool,
    n_weights: int,
    alpha_z: float,
    alpha_x: float,
    scaling: str,
    dims: str,
    orientation: str = "components",
) -> dict[str, Any]:
    keep = parse_last(last)
    if n_weights < 2:
        raise UsageError(f"--n-weights must be >= 2, got {n_weights}")
    if not (0 < alpha_z <= ALPHA_Z_MAX):  # NaN fails too
        raise UsageError(f"--alpha-z must be in (0, {ALPHA_Z_MAX:g}], got {alpha_z}")
    if not (ALPHA_X_MIN <= alpha_x <= ALPHA_X_MAX):
        raise UsageError(f"--alpha-x must be in [{ALPHA_X_MIN:g}, {ALPHA_X_MAX:g}], got {alpha_x}")
    given = load_demos(paths)
    demos = given if keep is None else given[-keep:]
    if aligned and len(demos) >= 2:
        demos, _ = align_demos(demos, len(demos) - 1, None, True)
    if orientation not in ORIENTATIONS:
        raise InvalidChoiceError("orientation", orientation, ORIENTATIONS)
    names = select_dims(demos[0], dims)
    quats: list[np.ndarray] = []
    if orientation == "quaternion":
        if not all(c in names for c in ("qw", "qx", "qy", "qz")):
            raise UsageError("--orientation quaternion needs the columns qw, qx, qy, qz")
        names = [n for n in names if n not in ("qw", "qx", "qy", "qz")]
    arrays = []
    dt = None
    for d in demos:
        step, V = uniform(d)
        dt = step if dt is None else dt
        cols = [d.columns.index(n) for n in names]
        Y = V[:, cols].copy()
        if "qw" in names:
            i = names.index("qw")
            Y[:, i : i + 4] = continuous(Y[:, i : i + 4])
        arrays.append(Y)
        if orientation == "quaternion":
            quats.append(V[:, [d.columns.index(c) for c in ("qw", "qx", "qy", "qz")]])
    assert dt is not None
    for d, Y in zip(demos, arrays, strict=True):
        if len(Y) < n_weights:
            raise UsageError(
                f"{d.path}: {len(Y)} samples{' after alignment' if aligned and len(demos) >= 2 else ''}"
                f" are fewer than the {n_weights} basis functions; use --n-weights {len(Y)} or fewer"
                f" (a basis per sample at most)"
            )
    try:
        dmp = fit_dmp(
            arrays,
            dt,
            DMPParams(n_weights=n_weights, alpha_z=alpha_z, alpha_x=alpha_x, scaling=scaling),
            tuple(names),
        )
        qdmp = fit_quat_dmp(quats, dt, dmp.params) if quats else None
    except ShapeError as exc:
        raise UsageError(str(exc)) from None
    extra: dict[str, Any] = {"template": demos[-1].metadata.get("template")}
    if qdmp is not None:
        extra["quaternion_dmp"] = quat_block(qdmp)
    save_model(out, dmp, [d.path for d in demos], aligned and len(demos) >= 2, extra)
    return {
        "dims": names,
        "n_demos": len(demos),
        "tau": dmp.tau,
        "used": [d.path for d in demos],
        "rule": selection_rule(keep, len(given)),
    }
