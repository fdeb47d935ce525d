"""Paper B's figures (matplotlib; the caller selects the backend), from arrays.

Paper B's layout itself was not available to this project; these follow what METHODS.md says it
plots ("Experiment set-ups", B): fig. 3, the longitudinal position and the angle about the
longitudinal axis over time for the demonstration, the reenactment and the fixed orientation
(here with the orthogonal force below them and the learned DMP's own reproduction, the modelled
trajectory, overlaid); fig. 5, the orthogonal and longitudinal forces over time (top row) and over
the longitudinal position (bottom row), a column per force. Across seeds: the wood removed per
stroke and in total per condition, and every seed's force profiles over the position.

Every force axis is :func:`~iakt_cli.runner.force_axis.robust_range`'s, one range for all the
series a figure compares, spikes beyond it marked at the edge with their peak.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from iakt_cli.runner.force_axis import Spike, mark_spikes, robust_range, spike_key, spikes


@dataclass(frozen=True)
class Trace:
    """One series: a log cut to its task interval, or the learned model's reproduction.

    t, x_mm: ``(n,)`` time [s] from the start of the task interval and longitudinal position
    [mm]; angle_deg: ``(n,)`` angle about the longitudinal axis [deg]; fz, fx: ``(n,)``
    orthogonal and longitudinal force [N] (None: not in the series, e.g. the model has no f_x);
    cutting: ``(n,)`` the sole on the wood (None: unknown, every sample counts for the force
    range); sets_range: whether the series counts for the force range at all (the model's
    reproduction is drawn on the logs' range)."""

    t: NDArray[np.float64]
    x_mm: NDArray[np.float64]
    angle_deg: NDArray[np.float64] | None = None
    fz: NDArray[np.float64] | None = None
    fx: NDArray[np.float64] | None = None
    cutting: NDArray[np.bool_] | None = None
    sets_range: bool = True


@dataclass(frozen=True)
class Style:
    label: str
    color: str
    ls: str
    lw: float = 0.8


# the series of a planing run, in drawing order: role -> how it is drawn and named in the key
ROLES = {
    "demo": Style("demonstration", "C0", "-"),
    "compliant": Style("reenactment", "C1", "-"),
    "fixed": Style("fixed orientation", "C2", "-."),
    "model": Style("learned model (DMP reproduction)", "k", "--", 0.7),
}
FORCES = {"fz": "orthogonal force $f_z$ [N]", "fx": "longitudinal force $f_x$ [N]"}
TIME = "time [s] (from the start of the task interval)"
POSITION = "longitudinal position x [mm]"


def _handle(style: Style) -> Any:
    from matplotlib.lines import Line2D

    return Line2D([], [], color=style.color, ls=style.ls, lw=1.2, label=style.label)


def _key(fig: Any, handles: list[Any], ncol: int | None = None) -> None:
    """One key for the figure, below its panels."""
    fig.legend(handles=handles, loc="outside lower center", ncol=ncol or len(handles), frameon=False)


def force_panels(
    axes: Sequence[Any],
    series: Sequence[Sequence[tuple[NDArray[np.float64], Trace, Style]]],
    component: str,
) -> bool:
    """Draw force ``component`` (``fz``/``fx``) of each panel's ``(abscissa, trace, style)``
    series into ``axes`` (one list per axis) on one robust range shared by all of them; spikes
    beyond it marked. Returns whether any spike was marked."""
    drawn = [
        tr for panel in series for _, tr, _ in panel if tr.sets_range and getattr(tr, component) is not None
    ]
    lo, hi = robust_range([getattr(tr, component) for tr in drawn], [tr.cutting for tr in drawn])
    marked = False
    for ax, panel in zip(axes, series, strict=True):
        found: list[tuple[Spike, Any]] = []
        for x, tr, st in panel:
            f = getattr(tr, component)
            if f is None:
                continue
            ax.plot(x, f, color=st.color, ls=st.ls, lw=st.lw)
            found += [(s, st.color) for s in spikes(x, f, lo, hi)]
        ax.axhline(0.0, color="0.7", lw=0.5, zorder=0)
        mark_spikes(ax, found, lo, hi)
        marked |= bool(found)
    return marked


def motion_figure(traces: dict[str, Trace], title: str) -> Any:
    """Paper B's fig. 3 in kind: longitudinal position, the angle about the longitudinal axis and
    the orthogonal force over time, one panel each (a shared time axis), every series of
    ``traces`` (role of :data:`ROLES` -> trace) overlaid."""
    import matplotlib.pyplot as plt

    fig, (a1, a2, a3) = plt.subplots(3, 1, figsize=(7.0, 7.0), sharex=True, layout="constrained")
    roles = [r for r in ROLES if r in traces]
    for r in roles:
        tr, st = traces[r], ROLES[r]
        a1.plot(tr.t, tr.x_mm, color=st.color, ls=st.ls, lw=st.lw)
        if tr.angle_deg is not None:
            a2.plot(tr.t, tr.angle_deg, color=st.color, ls=st.ls, lw=st.lw)
    spiked = force_panels([a3], [[(traces[r].t, traces[r], ROLES[r]) for r in roles]], "fz")
    a1.set_ylabel(POSITION)
    a2.set_ylabel("angle about the\nlongitudinal axis [deg]")
    a3.set_ylabel(FORCES["fz"])
    a3.set_xlabel(TIME)
    for ax in (a1, a2, a3):
        ax.grid(True, lw=0.3, color="0.85")
    _key(fig, [_handle(ROLES[r]) for r in roles] + ([spike_key()] if spiked else []), ncol=3)
    fig.suptitle(title)
    return fig


def forces_figure(traces: dict[str, Trace], title: str) -> Any:
    """Paper B's fig. 5 in kind: a column per force (orthogonal f_z, longitudinal f_x), over time
    in the top row and over the longitudinal position in the bottom row; each column on one force
    range, every series of ``traces`` overlaid."""
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(2, 2, figsize=(10.0, 6.5), sharey="col", layout="constrained")
    roles = [r for r in ROLES if r in traces]
    spiked = False
    for col, comp in enumerate(FORCES):
        spiked |= force_panels(
            [axs[0, col], axs[1, col]],
            [
                [(traces[r].t, traces[r], ROLES[r]) for r in roles],
                [(traces[r].x_mm, traces[r], ROLES[r]) for r in roles],
            ],
            comp,
        )
        axs[0, col].set_title(FORCES[comp].split(" [")[0])
        axs[0, col].set_xlabel(TIME)
        axs[1, col].set_xlabel(POSITION)
        for row in range(2):
            axs[row, col].set_ylabel(FORCES[comp])
            axs[row, col].grid(True, lw=0.3, color="0.85")
    for row in range(2):  # the time axes and the position axes each on one range
        axs[row, 1].sharex(axs[row, 0])
    _key(fig, [_handle(ROLES[r]) for r in roles] + ([spike_key()] if spiked else []))
    fig.suptitle(title)
    return fig


def seed_color(i: int) -> str:
    """The colour of the ``i``-th seed drawn (from 0)."""
    return f"C{i % 10}"


def force_profiles_figure(by_role: dict[str, dict[int, Trace]], title: str) -> Any:
    """Every seed's force profiles over the longitudinal position: a row per force (f_z, f_x), a
    column per series (``by_role``: role -> seed -> trace), a colour per seed; all panels on one
    position range, each row on one force range."""
    import matplotlib.pyplot as plt

    roles = [r for r in ROLES if r in by_role]
    seeds = sorted({s for per in by_role.values() for s in per})
    n = max(1, len(roles))
    fig, axs = plt.subplots(
        2, n, figsize=(3.6 * n, 5.8), sharex=True, sharey="row", squeeze=False, layout="constrained"
    )
    spiked = False
    for row, comp in enumerate(FORCES):
        panels = [
            [
                (tr.x_mm, tr, Style(f"seed {s}", seed_color(seeds.index(s)), "-", 0.6))
                for s, tr in sorted(by_role[r].items())
            ]
            for r in roles
        ]
        spiked |= force_panels(list(axs[row]), panels, comp)
        axs[row, 0].set_ylabel(FORCES[comp])
    for col, r in enumerate(roles):
        axs[0, col].set_title(ROLES[r].label)
        axs[1, col].set_xlabel(POSITION)
        for row in range(2):
            axs[row, col].grid(True, lw=0.3, color="0.85")
    handles = [_handle(Style(f"seed {s}", seed_color(i), "-")) for i, s in enumerate(seeds)]
    _key(fig, handles + ([spike_key()] if spiked else []), ncol=min(len(handles) + 1, 8))
    fig.suptitle(title)
    return fig


def removal_figure(per_stroke: dict[str, dict[int, list[float]]], title: str) -> Any:
    """The wood removed across seeds (``per_stroke``: role -> seed -> volume per stroke [mm³]):
    left, per stroke, each seed's value and the mean ± SD over the seeds per series; right, the
    total per series, one line per seed joining its series."""
    import matplotlib.pyplot as plt

    roles = [r for r in ROLES if r in per_stroke]
    seeds = sorted({s for per in per_stroke.values() for s in per})
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10.0, 4.0), layout="constrained")
    width = 0.8 / max(1, len(roles))
    for i, r in enumerate(roles):
        st = ROLES[r]
        n = max((len(v) for v in per_stroke[r].values()), default=0)
        for k in range(n):
            vals = [v[k] for v in per_stroke[r].values() if len(v) > k]
            xk = k + 1 + (i - (len(roles) - 1) / 2) * width
            a1.plot([xk] * len(vals), vals, ls="none", marker="o", ms=3, mfc="none", color=st.color)
            sd = float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0
            a1.errorbar([xk], [float(np.mean(vals))], yerr=[sd], color=st.color, marker="_", ms=10, capsize=3)
    n_max = max((len(v) for per in per_stroke.values() for v in per.values()), default=0)
    a1.set_xticks(range(1, n_max + 1))
    a1.set_xlabel("stroke (as the plank model counts them)")
    a1.set_ylabel("wood removed per stroke [mm³]")
    a1.set_ylim(bottom=0.0)
    xs = list(range(len(roles)))
    for j, s in enumerate(seeds):
        tot = [sum(per_stroke[r][s]) if s in per_stroke[r] else np.nan for r in roles]
        a2.plot(xs, tot, "o-", color=seed_color(j), lw=0.8, ms=3)
    means = [[sum(v) for v in per_stroke[r].values()] for r in roles]
    a2.errorbar(
        xs, [float(np.mean(m)) for m in means],
        yerr=[float(np.std(m, ddof=1)) if len(m) > 1 else 0.0 for m in means],
        ls="none", marker="_", ms=14, capsize=4, color="k",
    )  # fmt: skip
    a2.set_xticks(xs, [ROLES[r].label for r in roles])
    a2.set_xlim(-0.5, len(roles) - 0.5)
    a2.set_ylabel("wood removed in total [mm³]")
    a2.set_ylim(bottom=0.0)
    for ax in (a1, a2):
        ax.grid(True, axis="y", lw=0.3, color="0.85")
    from matplotlib.lines import Line2D

    a1.legend(
        handles=[Line2D([], [], color=ROLES[r].color, marker="o", mfc="none", ls="none", label=ROLES[r].label)
                 for r in roles]
        + [Line2D([], [], color="0.3", marker="_", ms=10, ls="none", label="mean ± SD over the seeds")],
    )  # fmt: skip
    a2.legend(
        handles=[Line2D([], [], color=seed_color(j), marker="o", ms=3, lw=0.8, label=f"seed {s}")
                 for j, s in enumerate(seeds)]
        + [Line2D([], [], color="k", marker="_", ms=14, ls="none", label="mean ± SD")],
    )  # fmt: skip
    fig.suptitle(title)
    return fig
