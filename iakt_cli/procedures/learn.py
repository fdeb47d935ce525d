"""``iakt learn``: a DMP from the last K (aligned) demonstrations.

Which demonstrations: the last ``K`` in the order given (``--last K``, default 3: paper A's
retention rule), or every one (``--last 0`` or ``--last all``). The result names the files used.
Which dimensions: ``--dims``, or by default (``auto``) those the demonstrations' task's method
learns, as their logs record it (``learned_dims``: the square x, y, z as paper A; planing paper
B's 8), else (recordings that name none: CSV files, other tools' logs) every one they hold. A
model always holds the position x, y, z: replay drives the tool by it.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from iakt_cli.contract import POSE_COLS
from iakt_cli.dmp import DMPParams, fit_dmp
from iakt_cli.dmp_quat import fit_quat_dmp
from iakt_cli.errors import InvalidChoiceError, ShapeError, UsageError
from iakt_cli.model_file import check_dims, quat_block, save_model
from iakt_cli.procedures.align import align_demos, load_demos
from iakt_cli.recordings import Demo
from iakt_cli.resample import uniform_grid
from iakt_cli.rotations import continuous
from iakt_cli.tasks.base import recorded_options

if TYPE_CHECKING:  # annotations only: config imports this module to check its values
    from iakt_cli.config import LearnConfig

ALL_DIMS = ("x", "y", "z", "qw", "qx", "qy", "qz", "fz")


QUAT = ("qw", "qx", "qy", "qz")


def parse_dims(dims: str) -> list[str] | None:
    """``--dims``: ``'auto'`` (None: the demonstrations tell, :func:`select_dims`) or a comma
    list of :data:`ALL_DIMS`, none empty or twice, x, y, z among them; the orientation is a unit
    quaternion, learned whole: ``qw, qx, qy, qz`` all four, in that order, one after the other,
    or none of them."""
    if dims.strip() == "auto":
        return None
    want = [s.strip() for s in dims.split(",")]
    if not any(want):
        raise UsageError(f"--dims {dims!r}: no dimensions given; a comma list such as x,y,z, or auto")
    if any(not w for w in want):
        raise UsageError(f"--dims {dims!r}: an empty dimension name; give a comma list such as x,y,z")
    for w in want:
        if w not in ALL_DIMS:
            raise InvalidChoiceError("dimension", w, ALL_DIMS)
    check_dims(want, f"--dims {dims!r}")
    q = [w for w in want if w in QUAT]
    if q:
        i = want.index(q[0])
        if tuple(want[i : i + 4]) != QUAT:
            raise UsageError(
                f"--dims {dims!r}: the orientation is learned as a whole quaternion; give qw,qx,qy,qz "
                "together and in that order, or none of them"
            )
    missing = [c for c in POSE_COLS if c not in want]
    if missing:
        raise UsageError(
            f"--dims {dims!r}: a model needs the position x, y, z (replay drives the tool by it); "
            f"add {', '.join(missing)}"
        )
    return want


def recorded_dims(demos: list[Demo]) -> tuple[list[str], str] | None:
    """The dimensions the demonstrations' logs record their task's method learns
    (``learned_dims``) and the task, or None when none records them; logs that record different
    ones are refused."""
    seen = {
        tuple(v): d
        for d in demos
        if isinstance(v := d.metadata.get("learned_dims"), list) and all(isinstance(c, str) for c in v)
    }
    if len(seen) > 1:
        shown = "; ".join(f"{d.path}: {', '.join(v)}" for v, d in seen.items())
        raise UsageError(f"the demonstrations record different tasks' dimensions ({shown}); give --dims")
    if not seen:
        return None
    [(dims, d)] = seen.items()
    return list(dims), str(d.metadata.get("task", "the task"))


def select_dims(demos: list[Demo], dims: str) -> tuple[list[str], str]:
    """The dimensions to learn (module docstring) and why, in words (printed by the CLI)."""
    want = parse_dims(dims)
    why = f"--dims {dims.strip()}"
    demo = demos[0]
    if want is None:
        recorded = recorded_dims(demos)
        if recorded is not None:
            want = parse_dims(",".join(recorded[0]))
            why = f"the {recorded[1]} task's method, as its logs record; --dims for others"
        else:  # a recording with part of a quaternion has no orientation to learn
            want = [c for c in ALL_DIMS if c in demo.columns]
            check_dims(want, f"{demo.path} (--dims auto; give --dims without them)")
            if not all(c in want for c in POSE_COLS):
                raise UsageError(f"{demo.path}: has no position x, y, z to learn")
            why = "all the recordings hold: they name no task's method; --dims for others"
    assert want is not None
    for w in want:
        if w not in demo.columns:
            raise UsageError(f"{demo.path}: has no column {w!r} for dimension {w}")
    return want, why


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


def demonstrations_agree(demos: list[Demo], key: str, number: bool) -> Any:
    """The value of ``key`` in every demonstration's config (its log's metadata) when every one
    records the same ``number`` (as a float) or, else, text; None otherwise (CSV
    recordings, other tools' logs, logs from before the key was a config value, demonstrations
    that differ). Used for the robot (``joint_friction_fraction``: a replay of the model
    simulates that robot unless told otherwise) and the ``task`` (a replay refuses another)."""
    seen = set()
    for d in demos:
        cfg = d.metadata.get("config")
        v: Any = cfg.get(key) if isinstance(cfg, dict) else None
        if not (isinstance(v, int | float) and not isinstance(v, bool) if number else isinstance(v, str)):
            return None
        seen.add(float(v) if number else v)
    return seen.pop() if len(seen) == 1 else None


@dataclass(frozen=True)
class LearnResult:
    """What ``iakt learn`` learned: the model's ``dims``, the ``n_demos`` demonstrations ``used``
    (paths) by the selection ``rule``, and the primitive's duration ``tau`` [s]."""

    dims: list[str]
    n_demos: int
    tau: float
    used: list[str]
    rule: str
    dims_rule: str = "--dims"  # why these dimensions (select_dims)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def _check_quaternions(d: Demo) -> None:
    """A recording's orientation learned: no sample of it may be the zero quaternion (no
    orientation at all), named by file and time."""
    Q = d.cols(QUAT)
    if Q is None:
        return
    zero = np.flatnonzero(~np.any(Q != 0.0, axis=1))
    if zero.size:
        i = int(zero[0])
        raise ShapeError(
            f"{d.path}: the orientation at t = {d.t[i]:.6g} s (sample {i + 1}) is a zero quaternion "
            "(qw = qx = qy = qz = 0), no orientation; learn the position alone (--dims x,y,z) or "
            "fix the recording"
        )


def learn_files(cfg: LearnConfig, out: Path) -> LearnResult:
    """Learn the DMP ``cfg`` describes and write it to ``out`` (.json)."""
    keep, aligned, n_weights, orientation = cfg.last, cfg.aligned, cfg.n_weights, cfg.orientation
    given = load_demos(list(cfg.demos))
    demos = given if keep is None else given[-keep:]
    if aligned and len(demos) >= 2:
        demos, _ = align_demos(demos, len(demos) - 1, None, True)
    names, dims_rule = select_dims(demos, cfg.dims)
    quats: list[np.ndarray] = []
    if orientation == "quaternion":
        if not all(c in names for c in QUAT):
            raise UsageError(
                f"--orientation quaternion learns the orientation, but the dimensions learned "
                f"({', '.join(names)}: {dims_rule}) hold no qw, qx, qy, qz; give --dims with them"
            )
        names = [n for n in names if n not in QUAT]
    arrays = []
    dt = None
    for d in demos:
        if "qw" in names or orientation == "quaternion":
            _check_quaternions(d)
        step, V = uniform_grid(d.t, d.values)  # linear resampling if needed
        dt = step if dt is None else dt
        cols = [d.columns.index(n) for n in names]
        Y = V[:, cols].copy()
        if "qw" in names:
            i = names.index("qw")
            Y[:, i : i + 4] = continuous(Y[:, i : i + 4])
        arrays.append(Y)
        if orientation == "quaternion":
            quats.append(V[:, [d.columns.index(c) for c in QUAT]])
    assert dt is not None
    for d, Y in zip(demos, arrays, strict=True):
        if len(Y) < n_weights:
            raise UsageError(
                f"{d.path}: {len(Y)} samples{' after alignment' if aligned and len(demos) >= 2 else ''}"
                f" are fewer than the {n_weights} basis functions; use --n-weights {len(Y)} or fewer"
                f" (a basis per sample at most)"
            )
    try:
        params = DMPParams(n_weights=n_weights, alpha_z=cfg.alpha_z, alpha_x=cfg.alpha_x, scaling=cfg.scaling)
        dmp = fit_dmp(arrays, dt, params, tuple(names))
        qdmp = fit_quat_dmp(quats, dt, dmp.params) if quats else None
    except ShapeError as exc:
        raise UsageError(str(exc)) from None
    if "fz" in names:
        for d in demos:
            cfg_d = d.metadata.get("config")
            human = cfg_d.get("human") if isinstance(cfg_d, dict) else None
            if isinstance(human, dict) and human.get("grasp") == "tool":
                warnings.warn(
                    f"{d.path}: taught with --grasp tool, so its F/T reading (fz) is the hand's push "
                    f"and the contact together, not the contact force alone (--grasp wrist)",
                    stacklevel=2,
                )
    extra: dict[str, Any] = {"template": demos[-1].metadata.get("template")}
    friction = demonstrations_agree(demos, "joint_friction_fraction", True)
    if friction is not None:
        extra["robot"] = {"joint_friction_fraction": friction}
    task = demonstrations_agree(demos, "task", False)
    if task is not None:
        extra["task"] = task
        options = [recorded_options(d.metadata) for d in demos]
        if options[0] is not None and all(o == options[0] for o in options):
            extra["task_options"] = options[0]  # the set-up a replay on the task rebuilds
    if qdmp is not None:
        extra["quaternion_dmp"] = quat_block(qdmp)
    save_model(out, dmp, [d.path for d in demos], aligned and len(demos) >= 2, extra)
    used = [d.path for d in demos]
    return LearnResult(names, len(demos), float(dmp.tau), used, selection_rule(keep, len(given)), dims_rule)
