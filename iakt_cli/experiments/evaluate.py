"""``iakt evaluate``: the papers' metrics on simulated logs or recordings made elsewhere.

JSON output (``--json``)::

    {"logs": [{"path": str,
               "template_distance_mm": {"mean": float, "sd": float, "max": float, "n": int},
               "rmse": {"aligned": {"position_m": float, "fx_N": ..., "fy_N": ..., "fz_N": ...,
                                    "orientation_rad": ...},
                        "unaligned": {...}, "reference": str}}],      # rmse only with --reference
     "summary": {"template_distance_mm": {"mean": float, "sd": float, "n": int}},
     "groups": {"A": {"members": [...], "mean": float, "sd": float, "n": int}, ...,
                "test": {"name": "wilcoxon" | "mannwhitneyu", "paired": bool,
                         "statistic": float, "p_value": float}}}     # groups only with --group

The group value is each member's mean template distance [mm]. Groups are paired when every
member carries a (seed, participant) key in its metadata and both groups hold the same keys
(Wilcoxon signed-rank on the pairs); otherwise they are independent (Mann-Whitney U).
"""

from __future__ import annotations

import glob as globmod
import json
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.dtw import dtw_align, warp_to_reference
from iakt_cli.errors import InputFileError, UsageError
from iakt_cli.metrics import quat_angle, resample_by_time, rmse, template_distance
from iakt_cli.recordings import FORCE_COLS, QUAT_COLS, Demo, read_demo


def parse_template(spec: str) -> np.ndarray | None:
    """``square`` -> None (read each log's metadata); a file of ``x,y,z`` rows; or
    ``"x,y,z;x,y,z;..."``. Returns ``(k, 3)`` [m]."""
    if spec == "square":
        return None
    p = Path(spec)
    if p.exists():
        rows = []
        for line in p.read_text().splitlines():
            line = line.strip()
            if not line or line.startswith("#") or line[0].isalpha():
                continue
            rows.append(line.replace(";", ",").split(","))
        text_rows = rows
    elif ";" in spec or spec.count(",") >= 2:
        text_rows = [r.split(",") for r in spec.split(";") if r.strip()]
    else:
        raise UsageError(f"--template must be 'square', a file, or 'x,y,z;x,y,z;...', got {spec!r}")
    try:
        C = np.array([[float(v) for v in r] for r in text_rows], dtype=np.float64)
    except ValueError:
        raise UsageError(f"--template {spec!r}: corner points must be numbers") from None
    if C.ndim != 2 or C.shape[1] != 3 or len(C) < 3:
        raise UsageError(f"--template {spec!r}: needs at least 3 points of x,y,z, got shape {C.shape}")
    return C


def corners_for(demo: Demo, template: np.ndarray | None) -> np.ndarray:
    if template is not None:
        return template
    t = demo.metadata.get("template")
    if t is None:
        raise UsageError(f"{demo.path}: no template in its metadata; give --template FILE or 'x,y,z;...'")
    return np.asarray(t, dtype=np.float64)


def contact_mask(demo: Demo) -> np.ndarray:
    if "contact" in demo.columns:
        return demo.col("contact") > 0.5
    return np.ones(len(demo.t), dtype=bool)


def rmse_block(ref: Demo, A: np.ndarray, cols: list[str]) -> dict[str, float]:
    """Position, force components and orientation errors of ``A`` (columns ``cols``, already on
    the reference's time base) against ``ref``."""
    out: dict[str, float] = {}
    idx = {c: i for i, c in enumerate(cols)}
    out["position_m"] = rmse(ref.positions, A[:, [idx[c] for c in "xyz"]])
    for c in FORCE_COLS:
        if c in idx and c in ref.columns:
            out[f"{c}_N"] = float(np.sqrt(np.mean((ref.col(c) - A[:, idx[c]]) ** 2)))
    if all(c in idx for c in QUAT_COLS) and ref.cols(QUAT_COLS) is not None:
        Qr = ref.cols(QUAT_COLS)
        assert Qr is not None
        Qa = A[:, [idx[c] for c in QUAT_COLS]]
        out["orientation_rad"] = float(np.sqrt(np.mean(quat_angle(Qr, Qa) ** 2)))
    return out


def rmse_against(demo: Demo, ref: Demo) -> dict[str, Any]:
    """RMSE after DTW temporal alignment onto the reference, and without (time-resampled)."""
    res = dtw_align(ref.positions, demo.positions, names=(ref.path, demo.path))
    qs = demo.quat_slice()
    W = warp_to_reference(res.path, demo.values, len(ref.t), qs)
    U = resample_by_time(demo.t - demo.t[0], demo.values, ref.t - ref.t[0])
    return {
        "reference": ref.path,
        "aligned": rmse_block(ref, W, demo.columns),
        "unaligned": rmse_block(ref, U, demo.columns),
    }


def pair_key(demo: Demo) -> tuple[Any, Any] | None:
    """(seed, participant) of the teach run a log comes from (a replication names its run in
    ``teach_config``); None for logs without that metadata."""
    cfg = demo.metadata.get("teach_config", demo.metadata.get("config"))
    seed = demo.metadata.get("seed")
    if seed is None or not isinstance(cfg, dict) or "human" not in cfg:
        return None
    return (seed, cfg["human"].get("participant"))


def group_test(groups: dict[str, list[dict[str, Any]]], paired_flag: bool | None) -> dict[str, Any]:
    from scipy import stats

    names = list(groups)
    if len(names) != 2:
        raise UsageError(f"comparisons need exactly two --group options, got {len(names)}")
    a, b = (groups[n] for n in names)
    keys_a = [m["key"] for m in a]
    keys_b = [m["key"] for m in b]
    have_keys = all(k is not None for k in keys_a + keys_b)
    same = (
        have_keys
        and sorted(map(str, keys_a)) == sorted(map(str, keys_b))
        and len(set(map(str, keys_a))) == len(keys_a)
    )
    if paired_flag is True and not (same or (not have_keys and len(a) == len(b))):
        raise UsageError(
            f"groups {names[0]} and {names[1]} cannot be paired: their members' "
            "(seed, participant) do not match one to one"
        )
    paired = same if paired_flag is None else paired_flag
    if paired:
        if have_keys:
            a = sorted(a, key=lambda m: str(m["key"]))
            b = sorted(b, key=lambda m: str(m["key"]))
        x = np.array([m["value"] for m in a])
        y = np.array([m["value"] for m in b])
        if np.all(x == y):
            stat, p = 0.0, 1.0
        else:
            r = stats.wilcoxon(x, y)
            stat, p = float(r.statistic), float(r.pvalue)
        name = "wilcoxon"
    else:
        r = stats.mannwhitneyu([m["value"] for m in a], [m["value"] for m in b], alternative="two-sided")
        stat, p, name = float(r.statistic), float(r.pvalue), "mannwhitneyu"
    return {"name": name, "paired": bool(paired), "statistic": stat, "p_value": p}


def evaluate(
    paths: list[Path],
    template_spec: str = "square",
    reference: Path | None = None,
    group_specs: list[str] | None = None,
    paired: bool | None = None,
) -> dict[str, Any]:
    template = parse_template(template_spec)
    groups_in: dict[str, list[Path]] = {}
    for spec in group_specs or []:
        if "=" not in spec:
            raise UsageError(f"--group must be NAME=GLOB, got {spec!r}")
        name, pattern = spec.split("=", 1)
        members = sorted(Path(p) for p in globmod.glob(pattern))
        if len(members) < 2:
            raise UsageError(
                f"group {name!r} ({pattern}) has {len(members)} member(s); a comparison needs at least 2"
            )
        groups_in[name] = members
    all_paths = list(dict.fromkeys([*paths, *[p for ms in groups_in.values() for p in ms]]))
    if not all_paths:
        raise UsageError("no logs given")
    ref = read_demo(reference) if reference is not None else None
    rows: list[dict[str, Any]] = []
    by_path: dict[str, dict[str, Any]] = {}
    for p in all_paths:
        d = read_demo(p)
        mask = contact_mask(d)
        if not mask.any():
            raise InputFileError(f"{p}: no samples in contact with the paper")
        row: dict[str, Any] = {
            "path": str(p),
            "template_distance_mm": template_distance(d.positions[mask], corners_for(d, template)),
        }
        if ref is not None:
            row["rmse"] = rmse_against(d, ref)
        rows.append(row)
        by_path[str(p)] = {"row": row, "key": pair_key(d)}
    means = np.array([r["template_distance_mm"]["mean"] for r in rows])
    out: dict[str, Any] = {
        "logs": rows,
        "summary": {
            "template_distance_mm": {
                "mean": float(means.mean()),
                "sd": float(means.std(ddof=1)) if len(means) > 1 else 0.0,
                "n": int(len(means)),
            }
        },
    }
    if groups_in:
        by_group = {
            n: [
                {
                    "path": str(p),
                    "key": by_path[str(p)]["key"],
                    "value": by_path[str(p)]["row"]["template_distance_mm"]["mean"],
                }
                for p in ps
            ]
            for n, ps in groups_in.items()
        }
        g: dict[str, Any] = {}
        for n, ms in by_group.items():
            v = np.array([m["value"] for m in ms])
            g[n] = {
                "members": [m["path"] for m in ms],
                "mean": float(v.mean()),
                "sd": float(v.std(ddof=1)),
                "n": int(len(v)),
            }
        g["test"] = group_test(by_group, paired)
        out["groups"] = g
    return out


def to_csv(result: dict[str, Any], path: Path) -> None:
    import pandas as pd

    flat = []
    for r in result["logs"]:
        row: dict[str, Any] = {"path": r["path"]}
        for k, v in r["template_distance_mm"].items():
            row[f"template_{k}_mm"] = v
        for kind in ("aligned", "unaligned"):
            for k, v in r.get("rmse", {}).get(kind, {}).items():
                row[f"rmse_{kind}_{k}"] = v
        flat.append(row)
    tmp = Path(str(path) + ".part")
    pd.DataFrame(flat).to_csv(tmp, index=False)
    tmp.replace(path)


def dumps(result: dict[str, Any]) -> str:
    return json.dumps(result, indent=2)
