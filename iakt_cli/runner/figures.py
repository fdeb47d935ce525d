"""Figures of the analysis step (matplotlib, Agg backend: the caller selects it), from logs.

Paths are drawn as paper A's figures 4 and 5: the paper seen from above, x [mm] up and y [mm]
to the left, the template square dashed; the drawn line solid, the tool's path while the marker
is lifted dotted.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from iakt_cli.recordings import read_demo


def _template(paths: list[Path]) -> np.ndarray | None:
    """The template corners ``(k, 3)`` [m] of the first log that names one."""
    for p in paths:
        t = read_demo(p).metadata.get("template")
        if t is not None:
            return np.asarray(t, dtype=np.float64)
    return None


def _square_axes(ax: Any, template: np.ndarray | None, title: str) -> None:
    if template is not None:
        T = np.vstack([template, template[:1]]) * 1e3
        ax.plot(T[:, 1], T[:, 0], "k--", lw=0.8, label="template")
    ax.set_aspect("equal")
    if not ax.xaxis_inverted():
        ax.invert_xaxis()
    ax.set_xlabel("y [mm]")
    ax.set_ylabel("x [mm]")
    ax.set_title(title, fontsize=9)


def _draw(ax: Any, path: Path, label: str | None, **kw: Any) -> None:
    """The drawn line solid; where the log says the marker was lifted (its pen-down signal) the
    tool's path is dotted, so a figure never shows a line that is not on the paper."""
    from iakt_cli.procedures.log_metrics import pen_signal

    d = read_demo(path)
    P = d.positions * 1e3
    _name, down = pen_signal(d)
    if down is None:  # no pen signal: the path as it is
        ax.plot(P[:, 1], P[:, 0], lw=0.8, label=label, **kw)
        return
    (line,) = ax.plot(P[:, 1], P[:, 0], lw=0.5, ls=":", **kw)
    drawn = np.where(down[:, None], P, np.nan)
    ax.plot(drawn[:, 1], drawn[:, 0], lw=0.9, label=label, color=line.get_color(), **kw)


def paths_figure(groups: dict[str, list[Path]], suptitle: str = "") -> Any:
    """One panel per group with all its logs' tool paths on the template."""
    import matplotlib.pyplot as plt

    n = max(1, len(groups))
    fig, axs = plt.subplots(1, n, figsize=(4.5 * n, 4.5), squeeze=False)
    for ax, (g, paths) in zip(axs[0], groups.items(), strict=False):
        _square_axes(ax, _template(paths), f"{g} (n = {len(paths)})")
        for p in paths:
            _draw(ax, p, None, alpha=0.7)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    return fig


def overlay_figure(panels: list[tuple[str, dict[str, Path]]], suptitle: str = "") -> Any:
    """One panel per run, its logs (``{label: path}``) overlaid on the template."""
    import matplotlib.pyplot as plt

    n = max(1, len(panels))
    cols = min(n, 3)
    rows = (n + cols - 1) // cols
    fig, axs = plt.subplots(rows, cols, figsize=(4.5 * cols, 4.5 * rows), squeeze=False)
    for ax in axs.flat[n:]:
        ax.axis("off")
    for ax, (title, logs) in zip(axs.flat, panels, strict=False):
        _square_axes(ax, _template(list(logs.values())), title)
        for label, p in logs.items():
            _draw(ax, p, label)
        ax.legend(fontsize=7)
    if suptitle:
        fig.suptitle(suptitle, fontsize=10)
    fig.tight_layout()
    return fig


def paired_figure(values: dict[str, dict[Any, float]], ylabel: str, title: str) -> Any:
    """Box plot per group and a line for each key present in every group (a paired person)."""
    import matplotlib.pyplot as plt

    names = list(values)
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(names), 4))
    common = sorted(set.intersection(*(set(v) for v in values.values())), key=str) if values else []
    for k in common:
        ax.plot(range(len(names)), [values[g][k] for g in names], "o-", color="0.6", lw=0.8, ms=3)
    ax.boxplot([list(values[g].values()) for g in names], positions=list(range(len(names))), widths=0.3)
    ax.set_xticks(list(range(len(names))), names)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def trials_figure(series: dict[str, list[tuple[int, float]]], ylabel: str, title: str) -> Any:
    """One line per group: the value of each trial ``(k, value)`` against the trial number."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for g, pts in series.items():
        pts = sorted(pts)
        ax.plot([k for k, _ in pts], [v for _, v in pts], "o-", label=g, ms=4)
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def sensitivity_figure(panels: dict[str, list[tuple[float, dict[str, list[float]]]]], param: str) -> Any:
    """One panel per metric (``panels``: y label -> points), each the mean ± SD per group against
    the parameter's value (a point: value -> group -> values)."""
    import matplotlib.pyplot as plt

    n = max(1, len(panels))
    fig, axs = plt.subplots(1, n, figsize=(5.5 * n, 3.8), squeeze=False)
    for ax, (ylabel, points) in zip(axs[0], panels.items(), strict=False):
        groups = sorted({g for _, v in points for g in v})
        for g in groups:
            xs = [x for x, v in points if v.get(g)]
            ms = [float(np.mean(v[g])) for _, v in points if v.get(g)]
            sd = [float(np.std(v[g], ddof=1)) if len(v[g]) > 1 else 0.0 for _, v in points if v.get(g)]
            ax.errorbar(xs, ms, yerr=sd, marker="o", capsize=3, label=g)
        ax.set_xlabel(param)
        ax.set_ylabel(ylabel)
        ax.set_title(f"sensitivity: {param}", fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    return fig
