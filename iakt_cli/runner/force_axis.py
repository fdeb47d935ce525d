"""Force axes that show the process: the range the cutting forces take, spikes marked at its edge.

The plane's touchdown on the wood gives F/T spikes of several hundred newtons lasting a few
samples, while the cutting forces of a stroke are tens of newtons. An axis scaled to the spikes
squeezes the strokes into its bottom few percent; :func:`robust_range` instead takes a high
percentile of the forces while the sole is on the wood (the log's ``contact`` column), the widest
over every series a figure compares (one range for all), with a margin. Samples beyond it are drawn
clipped by the axis, and :func:`mark_spikes` puts a marker at the edge for each excursion, with
the peak value written beside it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

PERCENTILE = 99.0  # of |F| while cutting: the spikes are < 1 % of those samples
PAD = 0.25  # margin on each side, a fraction of the percentile span
MIN_SPAN = 1.0  # [N] the narrowest range (no contact force at all: a flat trace)
SPIKE_GID = "spike"  # the gid of the spike markers (tests and readers of SVGs find them by it)
NOTE_MERGE = 0.03  # spikes closer than this fraction of the x span share one value note


@dataclass(frozen=True)
class Spike:
    """One excursion beyond the axis range: where its extreme sample is on the plotted abscissa,
    its value [N], and whether it leaves the range above (else below)."""

    x: float
    peak: float
    above: bool


def robust_range(
    forces: Sequence[NDArray[np.float64]], cutting: Sequence[NDArray[np.bool_] | None]
) -> tuple[float, float]:
    """The axis range ``(lo, hi)`` [N] for force traces ``forces[i] (n_i,)``: from the lowest
    ``100 - PERCENTILE`` to the highest ``PERCENTILE`` percentile of any one trace's samples while
    cutting (``cutting[i] (n_i,)``; None: all its samples), widened to include 0 and padded by
    ``PAD`` of the span on both sides. Per trace, so that a short spike (a few samples of each
    trace) stays beyond the percentile however many traces are pooled; a trace with no cutting
    sample does not count (every sample of every trace does when none has one)."""
    picked = [
        np.asarray(f, dtype=np.float64)[np.asarray(c, dtype=bool)] if c is not None else np.asarray(f)
        for f, c in zip(forces, cutting, strict=True)
    ]
    if not any(p.size for p in picked):
        picked = [np.asarray(f, dtype=np.float64) for f in forces]
    picked = [p[np.isfinite(p)] for p in picked]
    picked = [p for p in picked if p.size]
    if not picked:
        return -MIN_SPAN, MIN_SPAN
    lo = min(0.0, *(float(np.percentile(p, 100.0 - PERCENTILE)) for p in picked))
    hi = max(0.0, *(float(np.percentile(p, PERCENTILE)) for p in picked))
    span = max(hi - lo, MIN_SPAN)
    return lo - PAD * span, hi + PAD * span


def spikes(x: NDArray[np.float64], f: NDArray[np.float64], lo: float, hi: float) -> list[Spike]:
    """Each run of consecutive samples of ``f (n,)`` beyond ``[lo, hi]`` (on one side), as its
    extreme sample at abscissa ``x (n,)``."""
    f = np.asarray(f, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    side = np.where(f > hi, 1, np.where(f < lo, -1, 0))
    out: list[Spike] = []
    i, n = 0, len(f)
    while i < n:
        if side[i] == 0:
            i += 1
            continue
        j = i
        while j + 1 < n and side[j + 1] == side[i]:
            j += 1
        seg = f[i : j + 1]
        k = i + int(np.argmax(seg) if side[i] > 0 else np.argmin(seg))
        out.append(Spike(float(x[k]), float(f[k]), bool(side[i] > 0)))
        i = j + 1
    return out


def mark_spikes(ax: Any, found: Sequence[tuple[Spike, Any]], lo: float, hi: float) -> None:
    """Draw ``found`` (each spike with its trace's colour) on ``ax``, whose y range is set to
    ``[lo, hi]`` here: a triangle at the upper or lower edge, and inside the axis the peak value
    [N], one note for spikes near each other (the largest of them)."""
    ax.set_ylim(lo, hi)
    if not found:
        return
    x0, x1 = ax.get_xlim()
    merge = NOTE_MERGE * abs(x1 - x0)
    for above in (True, False):
        edge = hi if above else lo
        group = sorted((s for s in found if s[0].above == above), key=lambda s: s[0].x)
        for s, color in group:
            ax.plot(
                [s.x], [edge], ls="none", marker="^" if above else "v", ms=4, color=color,
                clip_on=False, zorder=5, gid=SPIKE_GID,
            )  # fmt: skip
        notes: list[list[Spike]] = []
        for s, _ in group:
            if notes and s.x - notes[-1][-1].x <= merge:
                notes[-1].append(s)
            else:
                notes.append([s])
        for near in notes:
            peak = max(near, key=lambda s: abs(s.peak))
            ax.annotate(
                f"{peak.peak:.0f}", xy=(peak.x, edge), xytext=(0, -5 if above else 5),
                textcoords="offset points", ha="center", va="top" if above else "bottom",
                fontsize=5.5, color="0.25",
            )  # fmt: skip


def spike_key() -> Any:
    """A legend handle for the spike markers (their colour is the trace's)."""
    from matplotlib.lines import Line2D

    return Line2D([], [], ls="none", marker="^", ms=4, color="0.3", label="beyond the axis (peak in N)")
