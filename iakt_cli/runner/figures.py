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
        ax.plot(T[:, 1], T[:, 0], color="k", ls="--", lw=0.8)
    ax.set_aspect("equal")
    if not ax.xaxis_inverted():
        ax.invert_xaxis()
    ax.set_xlabel("y [mm]")
    ax.set_ylabel("x [mm]")
    ax.set_title(title)


def _draw(ax: Any, path: Path, color: Any, width: float = 1.0) -> bool:
    """The drawn line solid; where the log says the marker was lifted (its pen-down signal) the
    tool's path is dotted, so a figure never shows a line that is not on the paper. ``width``
    scales the line widths. Returns whether a lifted part was drawn."""
    from iakt_cli.procedures.log_metrics import pen_signal

    d = read_demo(path)
    P = d.positions * 1e3
    _name, down = pen_signal(d)
    if down is None:  # no pen signal: the path as it is
        ax.plot(P[:, 1], P[:, 0], lw=0.8 * width, color=color)
        return False
    ax.plot(P[:, 1], P[:, 0], lw=0.5 * width, ls=":", color=color)
    drawn = np.where(down[:, None], P, np.nan)
    ax.plot(drawn[:, 1], drawn[:, 0], lw=0.9 * width, color=color)
    return bool((~down).any())


def colors(n: int) -> list[Any]:
    """``n`` distinguishable colours: matplotlib's ten-colour cycle, or for more a sequential
    map sampled evenly (neighbours in order stay apart in hue)."""
    import matplotlib

    if n <= 10:
        return [f"C{i}" for i in range(n)]
    cmap = matplotlib.colormaps["turbo"]
    return [cmap(0.05 + 0.9 * i / (n - 1)) for i in range(n)]


def style_key(template: bool, lifted: bool) -> list[Any]:
    """Legend handles of the line styles of a path figure."""
    from matplotlib.lines import Line2D

    out = [Line2D([], [], color="0.2", lw=0.9, label="drawn (marker on the paper)")]
    if lifted:
        out.append(Line2D([], [], color="0.2", lw=0.6, ls=":", label="tool path, marker lifted"))
    if template:
        out.insert(0, Line2D([], [], color="k", lw=0.8, ls="--", label="template square"))
    return out


def color_key(labels: list[str], cols: list[Any], widths: list[float] | None = None) -> list[Any]:
    from matplotlib.lines import Line2D

    ws = widths or [1.0] * len(labels)
    return [
        Line2D([], [], color=c, lw=1.5 * w, label=lab) for lab, c, w in zip(labels, cols, ws, strict=True)
    ]


def _panel_grid(n: int, cols: int, size: float = 3.6) -> tuple[Any, Any]:
    """``n`` panels on shared x and y axes (compared side by side: one range for all)."""
    import matplotlib.pyplot as plt

    rows = (n + cols - 1) // cols
    fig, axs = plt.subplots(
        rows, cols, figsize=(size * cols + 3.0, size * rows + 0.6), squeeze=False,
        sharex=True, sharey=True, layout="constrained",
    )  # fmt: skip
    for ax in axs.flat[n:]:
        ax.axis("off")
    for ax in axs.flat[:n]:  # every panel keeps its tick labels (a row may end above an empty one)
        ax.tick_params(labelbottom=True, labelleft=True)
    return fig, axs


def _key(fig: Any, handles: list[Any], title: str | None = None) -> None:
    n = len(handles)
    fig.legend(
        handles=handles, loc="outside right upper", title=title, ncol=1 if n <= 16 else 2, frameon=False
    )


def paths_figure(groups: dict[str, list[tuple[str, Path]]], suptitle: str = "", what: str = "") -> Any:
    """One panel per group (``groups``: panel title -> ``[(label, log)]``) with its logs' tool
    paths on the template, all panels on one x and one y range; a log's colour is its label's,
    the same in every panel (e.g. trial k), and the key names every colour and line style.
    ``what``: the key's title for the colours (e.g. "trial")."""
    n = max(1, len(groups))
    fig, axs = _panel_grid(n, min(n, 3))
    labels = list(dict.fromkeys(lab for logs in groups.values() for lab, _ in logs))
    cols = dict(zip(labels, colors(len(labels)), strict=True))
    template = lifted = False
    for ax, (g, logs) in zip(axs.flat, groups.items(), strict=False):
        t = _template([p for _, p in logs])
        template |= t is not None
        _square_axes(ax, t, f"{g} (n = {len(logs)})")
        for lab, p in logs:
            lifted |= _draw(ax, p, cols[lab])
    _key(fig, style_key(template, lifted) + color_key(labels, list(cols.values())), what or None)
    if suptitle:
        fig.suptitle(suptitle)
    return fig


def overlay_figure(panels: list[tuple[str, dict[str, Path]]], suptitle: str = "") -> Any:
    """One panel per run (``panels``: title -> ``{label: log}``), its logs overlaid on the
    template, all panels on one x and one y range, one colour per label in every panel."""
    n = max(1, len(panels))
    fig, axs = _panel_grid(n, min(n, 3))
    labels = list(dict.fromkeys(lab for _, logs in panels for lab in logs))
    cols = dict(zip(labels, colors(len(labels)), strict=True))
    template = lifted = False
    # the first label's lines widest, so a later one drawn on top of it leaves it visible
    widths = {lab: 2.0 - i / max(1, len(labels) - 1) for i, lab in enumerate(labels)}
    for ax, (title, logs) in zip(axs.flat, panels, strict=False):
        t = _template(list(logs.values()))
        template |= t is not None
        _square_axes(ax, t, title)
        for lab, p in logs.items():
            lifted |= _draw(ax, p, cols[lab], widths[lab])
    key = color_key(labels, list(cols.values()), [widths[lab] for lab in labels])
    _key(fig, style_key(template, lifted) + key)
    if suptitle:
        fig.suptitle(suptitle)
    return fig


def paired_figure(values: dict[str, dict[Any, float]], ylabel: str, title: str, pair: str = "run") -> Any:
    """Box plot per group and a grey line for each key present in every group (``pair``: what a
    key is, e.g. a participant), all on one axis; the key names both."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    names = list(values)
    fig, ax = plt.subplots(figsize=(2.8 + 1.6 * len(names), 4), layout="constrained")
    common = sorted(set.intersection(*(set(v) for v in values.values())), key=str) if values else []
    for k in common:
        ax.plot(range(len(names)), [values[g][k] for g in names], "o-", color="0.6", lw=0.8, ms=3)
    ax.boxplot([list(values[g].values()) for g in names], positions=list(range(len(names))), widths=0.3)
    ax.set_xticks(list(range(len(names))), names)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    handles = [
        Patch(facecolor="none", edgecolor="k", label="median, quartiles, 1.5 IQR whiskers"),
        Line2D([], [], color="C1", lw=1.0, label="median"),
    ]
    if common:
        handles.append(Line2D([], [], color="0.6", marker="o", ms=3, lw=0.8, label=f"one {pair} (paired)"))
    ax.legend(handles=handles, loc="best")
    return fig


TRIAL_MARKERS = ("o", "s", "^", "D", "v")


def trials_figure(series: dict[str, list[tuple[int, float]]], ylabel: str, title: str) -> Any:
    """One line per group (its own colour and marker, in the key): the value of each trial
    ``(k, value)`` against the trial number."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
    for i, (g, pts) in enumerate(series.items()):
        pts = sorted(pts)
        marker = TRIAL_MARKERS[i % len(TRIAL_MARKERS)]
        ax.plot([k for k, _ in pts], [v for _, v in pts], marker=marker, ls="-", label=g, ms=4, color=f"C{i}")
    ax.set_xlabel("trial")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend()
    return fig


def sensitivity_figure(
    panels: dict[str, list[tuple[float, dict[str, list[float]]]]],
    param: str,
    names: dict[str, str] | None = None,
) -> Any:
    """One panel per metric (``panels``: y label -> points), each the mean ± SD per group against
    the parameter's value (a point: value -> group -> values); ``names``: a group's name in the
    key (default the group itself)."""
    import matplotlib.pyplot as plt

    names = names or {}
    n = max(1, len(panels))
    fig, axs = plt.subplots(1, n, figsize=(5.0 * n, 3.8), squeeze=False, layout="constrained")
    for ax, (ylabel, points) in zip(axs[0], panels.items(), strict=False):
        groups = sorted({g for _, v in points for g in v})
        for i, g in enumerate(groups):
            xs = [x for x, v in points if v.get(g)]
            ms = [float(np.mean(v[g])) for _, v in points if v.get(g)]
            sd = [float(np.std(v[g], ddof=1)) if len(v[g]) > 1 else 0.0 for _, v in points if v.get(g)]
            ax.errorbar(
                xs, ms, yerr=sd, marker=TRIAL_MARKERS[i % len(TRIAL_MARKERS)], capsize=3, color=f"C{i}",
                label=f"{names.get(g, g)} (mean ± SD)",
            )  # fmt: skip
        ax.set_xlabel(param.replace("_", " "))
        ax.set_ylabel(ylabel)
        ax.legend()
    fig.suptitle(f"Sensitivity to {param.replace('_', ' ')}")
    return fig
