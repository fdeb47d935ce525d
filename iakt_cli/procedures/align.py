"""``iakt align``: time alignment of recorded or simulated demonstrations."""

from __future__ import annotations

import shutil
import tempfile
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.atomic import write_json_atomic
from iakt_cli.checks import check_distinct_inputs
from iakt_cli.dtw import crosswarp
from iakt_cli.errors import InputFileError, ShapeError, UsageError
from iakt_cli.recordings import POSE_COLS, Demo, read_batch, task_interval, write_csv, write_demo_mcap


def cut_to_interval(d: Demo) -> Demo:
    """The demonstration inside its log's task interval (:func:`recordings.task_interval`),
    its time starting at 0; the whole recording when it marks none."""
    cut, iv = task_interval(d)
    if iv is None:
        if "interval" in d.metadata:
            raise InputFileError(
                f"{d.path}: its task interval {d.metadata['interval']} holds fewer than 2 samples"
            )
        return d
    md = {**d.metadata, "cut_to_interval": iv}
    return Demo(d.path, cut.t - cut.t[0], cut.columns, cut.values, md, d.source)


def load_demos(paths: list[Path]) -> list[Demo]:
    """Read every file, cut to its task interval (:func:`cut_to_interval`), with x, y, z first and
    identical column sets (named errors)."""
    demos = [cut_to_interval(d) for d in read_batch(paths)]
    if not demos:
        raise InputFileError("none of the logs given holds a recorded path")
    for d in demos:
        order = list(POSE_COLS) + [c for c in d.columns if c not in POSE_COLS]
        idx = [d.columns.index(c) for c in order]
        d.columns, d.values = order, d.values[:, idx]
        if len(d.t) < 2:
            raise InputFileError(f"{d.path}: needs at least 2 samples, has {len(d.t)}")
    ref_cols = demos[0].columns
    for d in demos[1:]:
        if d.columns != ref_cols:
            raise InputFileError(f"{d.path}: columns {d.columns} differ from {demos[0].path}'s {ref_cols}")
    return demos


def parse_reference(reference: str, n: int) -> int:
    if reference == "last":
        return n - 1
    try:
        k = int(reference)
    except ValueError:
        raise UsageError(f"--reference must be 'last' or an index 1..{n}, got {reference!r}") from None
    if not 1 <= k <= n:
        raise UsageError(f"--reference {k} is out of range; valid: 1..{n} or 'last'")
    return k - 1


def align_demos(
    demos: list[Demo], ref: int, window: float | None, cross: bool
) -> tuple[list[Demo], dict[str, Any]]:
    """Align ``demos`` onto ``demos[ref]``'s time base; returns new demos and a report."""
    if len(demos) < 2:
        raise UsageError(f"alignment needs at least 2 demonstrations, got {len(demos)}")
    qs = demos[0].quat_slice()
    try:
        res = crosswarp([d.values for d in demos], ref, window, cross, slice(0, 3), qs)
    except ShapeError as exc:
        raise UsageError(str(exc)) from None
    out = []
    R = demos[ref]
    for d, A in zip(demos, res.aligned, strict=True):
        md = dict(d.metadata)
        md.update({"aligned_to": R.path, "aligned_from": d.path})
        out.append(Demo(d.path, R.t.copy(), list(d.columns), A, md, d.source))
    rows = []
    for k, d in enumerate(demos):
        row: dict[str, Any] = {"path": d.path, "samples": int(len(d.t))}
        if k == ref:
            row["reference"] = True
        else:
            row["dtw_distance"], row["distance_after"] = res.distances_before[k], res.distances_after[k]
            row["path_length"] = res.path_lengths[k]
        rows.append(row)
    P = [a[:, :3] for a in res.aligned]
    pair = [float(np.abs(P[i] - P[j]).sum(axis=1).mean()) for i, j in combinations(range(len(P)), 2)]
    report = {
        "reference": R.path,
        "crosswarp": cross,
        "window": window,
        "demos": rows,
        "mean_pairwise_distance": float(np.mean(pair)),
        "samples_aligned": int(len(R.t)),
    }
    return out, report


def _bag_name(p: Path) -> str:
    """A bag's name: its directory's, or its file's without the suffix."""
    return p.name if p.is_dir() else p.stem


def align_files(
    paths: list[Path], out_dir: Path, reference: str, window: float | None, cross: bool
) -> dict[str, Any]:
    """Read, align and write; nothing is written to ``out_dir`` if anything fails."""
    demos = load_demos(paths)
    ref = parse_reference(reference, len(demos))
    check_distinct_inputs(paths)
    aligned, report = align_demos(demos, ref, window, cross)
    # a ROS 2 bag's aligned demonstration is a CSV recording named after the bag
    names = [Path(d.path).name if d.source != "ros2" else _bag_name(Path(d.path)) + ".csv" for d in demos]
    if len(set(names)) != len(names):
        names = [f"{i + 1:02d}_{n}" for i, n in enumerate(names)]
    for row, n in zip(report["demos"], names, strict=True):
        row["output"] = str(out_dir / n)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".align-", dir=out_dir.parent))
    try:
        for d, n in zip(aligned, names, strict=True):
            if n.lower().endswith(".mcap"):
                # the source's status and task interval belong to the source: the aligned demo is
                # cut to that interval and re-timed (its own record says so: cut_to_interval)
                md = {k: v for k, v in d.metadata.items() if not k.startswith("status.") and k != "interval"}
                write_demo_mcap(tmp / n, d, md)
            else:
                write_csv(tmp / n, d)
        write_json_atomic(tmp / "align_report.json", report)
        out_dir.mkdir(parents=True, exist_ok=True)
        for f in tmp.iterdir():
            f.replace(out_dir / f.name)
    except OSError as exc:  # a write refused (no space, ...): what was written went with tmp
        exc.__notes__ = [f"while writing the aligned demonstrations; nothing was written to {out_dir}"]
        raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return report
