"""Comparing two groups of logs on one per-log value: pairing by the teach run a log comes
from, and the papers' tests (Wilcoxon signed-rank when paired, Mann-Whitney U otherwise)."""

from __future__ import annotations

import glob as globmod
from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.errors import UsageError
from iakt_cli.recordings import Demo


def pair_key(demo: Demo) -> tuple[Any, Any] | None:
    """(seed, participant) of the teach run a log comes from (a replication names its run in
    ``teach_config``); None for logs without that metadata."""
    cfg = demo.metadata.get("teach_config", demo.metadata.get("config"))
    seed = demo.metadata.get("seed")
    if seed is None or not isinstance(cfg, dict) or "human" not in cfg:
        return None
    return (seed, cfg["human"].get("participant"))


def group_test(groups: dict[str, list[dict[str, Any]]], paired_flag: bool | None) -> dict[str, Any]:
    """The test between two groups of members ``{"path", "key", "value"}``; paired when the keys
    match one to one (or ``paired_flag`` says so)."""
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


TEST_KEY = "test"  # the result's key of the group test, beside the groups' names


def parse_group_specs(group_specs: list[str] | tuple[str, ...]) -> list[tuple[str, str]]:
    """``NAME=GLOB`` options -> ``(name, glob)`` pairs, checked without looking at any file: each
    has a name, none is named twice, none takes the group test's key ``"test"`` (the result holds
    the groups and the test side by side)."""
    out: list[tuple[str, str]] = []
    for spec in group_specs:
        if "=" not in spec:
            raise UsageError(f"--group must be NAME=GLOB, got {spec!r}")
        name, pattern = spec.split("=", 1)
        if not name.strip():
            raise UsageError(f"--group {spec!r} has no name; give NAME=GLOB")
        if name == TEST_KEY:
            raise UsageError(f"--group name {TEST_KEY!r} is the group test's own key; choose another name")
        if any(name == n for n, _ in out):
            raise UsageError(f"--group {name!r} is given twice; name each group once")
        out.append((name, pattern))
    return out


def resolve_groups(group_specs: list[str]) -> dict[str, list[Path]]:
    """``NAME=GLOB`` options -> each group's sorted member paths (at least 2 each, no log in two
    groups: the tests compare separate samples)."""
    groups: dict[str, list[Path]] = {}
    for name, pattern in parse_group_specs(group_specs):
        members = sorted(Path(p) for p in globmod.glob(pattern) if Path(p).is_file())
        if len(members) < 2:
            raise UsageError(
                f"group {name!r} ({pattern}) has {len(members)} member(s); a comparison needs at least 2"
            )
        for other, ms in groups.items():
            both = sorted({p.resolve() for p in ms} & {p.resolve() for p in members})
            if both:
                raise UsageError(
                    f"groups {other!r} and {name!r} both hold {both[0]}"
                    + (f" and {len(both) - 1} more log(s)" if len(both) > 1 else "")
                    + "; a log belongs to one group"
                )
        groups[name] = members
    return groups
