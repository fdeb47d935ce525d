"""The analysis figures: file formats and resolution, same bytes twice, shared ranges across the
compared panels, force axes on the cutting forces with spikes marked, a key for every style, the
modelled trajectory, and ``--figure-format`` refused in one line before any run.

Synthetic data throughout (arrays, a few small logs); nothing is simulated.
"""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_cli import one_line_error

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

from iakt_cli.runner.figure_files import figure_style, parse_formats, save_figure  # noqa: E402
from iakt_cli.runner.figures_b import ROLES, Trace, forces_figure, motion_figure  # noqa: E402
from iakt_cli.runner.force_axis import SPIKE_GID, robust_range  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SMOKE = ROOT / "experiments" / "smoke.toml"
SPIKE_N = 1000.0  # [N] a touchdown spike, far beyond the cutting forces
SPIKE_T = 1.2  # [s] where it is


def _cutting_trace(seed: int, spike: bool = True, dt: float = 0.002) -> Trace:
    """4 s sampled every ``dt`` [s]: 1 s in the air (0 N), 2.5 s cutting with f_z in [20, 60] N
    and f_x in [-40, -10] N, then lifted; a 3-sample spike of ``SPIKE_N`` at ``SPIKE_T`` in f_z."""
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, 4.0, dt)
    cut = (t >= 1.0) & (t < 3.5)
    fz = np.where(cut, rng.uniform(20.0, 60.0, t.size), 0.0)
    fx = np.where(cut, rng.uniform(-40.0, -10.0, t.size), 0.0)
    if spike:
        k = int(np.searchsorted(t, SPIKE_T))
        fz[k : k + 3] = [SPIKE_N / 2, SPIKE_N, SPIKE_N / 3]
    x = 550.0 + 40.0 * t
    return Trace(t, x, 0.01 * np.sin(t), fz, fx, cut)


def _traces(dt: float = 0.002) -> dict[str, Trace]:
    demo, re = _cutting_trace(1, dt=dt), _cutting_trace(2, spike=False, dt=dt)
    model = Trace(demo.t, demo.x_mm, demo.angle_deg, np.clip(demo.fz, 0, 60), None, None, False)
    return {"demo": demo, "compliant": re, "model": model}


def _png_dpm(data: bytes) -> tuple[int, int, int]:
    """The PNG pHYs chunk: pixels per unit x, y and the unit (1: metre)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    i = 8
    while i < len(data):
        (n,) = struct.unpack(">I", data[i : i + 4])
        kind = data[i + 4 : i + 8]
        if kind == b"pHYs":
            x, y, unit = struct.unpack(">IIB", data[i + 8 : i + 17])
            return x, y, unit
        i += 12 + n
    raise AssertionError("no pHYs chunk")


def _draw_and_save(out: Path) -> dict[str, bytes]:
    from iakt_cli.runner.figures import trials_figure

    out.mkdir()
    with figure_style():
        series = {"gravity compensation": [(1, 3.0), (2, 2.5)], "IAKT": [(1, 1.2), (2, 1.1)]}
        fig = trials_figure(series, "template distance [mm]", "A2: trial by trial")
        paths = save_figure(fig, out / "fig", ("png", "pdf", "svg"))
        plt.close(fig)
    return {p.suffix: p.read_bytes() for p in paths}


def test_formats_resolution_and_same_bytes_twice(tmp_path):
    a = _draw_and_save(tmp_path / "a")
    b = _draw_and_save(tmp_path / "b")
    assert set(a) == {".png", ".pdf", ".svg"}
    x, y, unit = _png_dpm(a[".png"])
    assert unit == 1 and x == y == round(300 / 0.0254)  # 300 dpi = 11811 px/m
    assert a[".pdf"].startswith(b"%PDF")
    root = ET.fromstring(a[".svg"])
    assert root.tag.endswith("svg")
    assert a == b  # no random ids (SVG) ...
    # ... and no dates: two saves within one second would not tell
    assert b"CreationDate" not in a[".pdf"] and b"dc:date" not in a[".svg"]


@pytest.mark.parametrize(
    "text,expect",
    [("png", ("png",)), ("svg, PNG ,svg", ("svg", "png")), ("pdf,png,svg", ("pdf", "png", "svg"))],
)
def test_figure_format_lists(text, expect):
    assert parse_formats(text) == expect


@pytest.mark.parametrize("bad,expect", [("jpg", "valid choices: png, pdf, svg"), ("png,", "--figure-format")])
def test_bad_figure_format_is_one_line_before_any_run(tmp_path, cli, bad, expect):
    out = tmp_path / "out"
    code, _o, err = cli("run", str(SMOKE), "--out", str(out), "--figure-format", bad)
    one_line_error(code, err, expect)
    assert not out.exists()  # refused before the output directory was made or a run started


def test_robust_range_holds_the_cutting_forces_not_the_spike():
    tr = [_cutting_trace(1), _cutting_trace(2)]
    lo, hi = robust_range([t.fz for t in tr], [t.cutting for t in tr])
    cut = np.concatenate([t.fz[t.cutting & (t.fz < SPIKE_N / 4)] for t in tr])
    assert lo <= 0.0 < cut.min() and cut.max() < hi < SPIKE_N / 3
    # the cutting forces fill the axis: their range is > 40 % of it (the spike's scale: 4 %)
    assert (cut.max() - cut.min()) / (hi - lo) > 0.4


def _spike_markers(ax: Any) -> list[Any]:
    return [ln for ln in ax.get_lines() if ln.get_gid() == SPIKE_GID]


def test_force_axis_marks_the_spike_at_its_edge_with_its_peak():
    with figure_style():
        fig = motion_figure(_traces(), "seed 1")
    ax = fig.axes[2]  # the orthogonal force
    lo, hi = ax.get_ylim()
    assert hi < SPIKE_N
    marks = _spike_markers(ax)
    assert len(marks) == 1  # one excursion: one marker, at the spike's time, on the upper edge
    (x,), (y,) = marks[0].get_data()
    assert x == pytest.approx(SPIKE_T, abs=0.01) and y == pytest.approx(hi)
    assert any(t.get_text() == f"{SPIKE_N:.0f}" for t in ax.texts)
    plt.close(fig)


def _styles(ax: Any) -> set[tuple[tuple[float, ...], str]]:
    """(colour, line style) of every data line of ``ax`` (not the spike markers, the zero line)."""
    out = set()
    for ln in ax.get_lines():
        if ln.get_gid() == SPIKE_GID or ln.get_linestyle() in ("None", "none", ""):
            continue
        if np.allclose(np.asarray(ln.get_ydata(), dtype=float), 0.0) and len(ln.get_ydata()) == 2:
            continue  # axhline(0)
        out.add((to_rgba(ln.get_color()), ln.get_linestyle()))
    return out


def _key_styles(fig: Any) -> set[tuple[tuple[float, ...], str]]:
    handles = [
        h for lg in [*fig.legends, *(a.get_legend() for a in fig.axes)] if lg for h in lg.legend_handles
    ]
    return {(to_rgba(h.get_color()), h.get_linestyle()) for h in handles if hasattr(h, "get_linestyle")}


@pytest.mark.parametrize("make", [motion_figure, forces_figure])
def test_every_plotted_style_is_in_the_key(make):
    with figure_style():
        fig = make(_traces(), "seed 1")
    plotted = set().union(*(_styles(ax) for ax in fig.axes))
    assert plotted and plotted <= _key_styles(fig)
    labels = {t.get_text() for lg in fig.legends for t in lg.get_texts()}
    drawn = {ROLES[r].label for r in _traces()} - ({ROLES["model"].label} if make is forces_figure else set())
    assert drawn <= labels
    assert "beyond the axis (peak in N)" in labels  # the spike marker too
    plt.close(fig)


def test_fig5_columns_share_the_force_range_and_rows_the_abscissa():
    with figure_style():
        fig = forces_figure(_traces(), "seed 1")
    (a, b), (c, d) = np.asarray(fig.axes).reshape(2, 2)
    fig.canvas.draw()
    assert a.get_ylim() == c.get_ylim() and b.get_ylim() == d.get_ylim()  # one force, one range
    assert a.get_xlim() == b.get_xlim() and c.get_xlim() == d.get_xlim()  # time, position
    assert a.get_ylim()[1] < SPIKE_N and b.get_ylim()[0] < -40.0 < 0.0 < b.get_ylim()[1]
    plt.close(fig)


def _log(path: Path, offset_mm: float) -> Path:
    from iakt_cli.recordings import Demo, write_demo_mcap

    s = np.linspace(0.0, 1.0, 200)
    P = np.column_stack([0.5 + 0.1 * s + offset_mm * 1e-3, 0.05 * np.sin(np.pi * s), np.full_like(s, 0.1)])
    vals = np.column_stack([P, (s < 0.8).astype(float)])
    write_demo_mcap(path, Demo(str(path), s, ["x", "y", "z", "contact"], vals), {})
    return path


def test_compared_path_panels_share_one_range_and_key_every_style(tmp_path):
    from iakt_cli.runner.figures import paths_figure

    g = {
        "gravity compensation": [("trial 1", _log(tmp_path / "a.mcap", 0.0))],
        "IAKT": [("trial 1", _log(tmp_path / "b.mcap", 30.0)), ("trial 2", _log(tmp_path / "c.mcap", 5.0))],
    }
    with figure_style():
        fig = paths_figure(g, "A2")
    fig.canvas.draw()
    a, b = (ax for ax in fig.axes if ax.get_visible() and ax.axison)
    assert a.get_xlim() == b.get_xlim() and a.get_ylim() == b.get_ylim()
    assert a.get_ylim()[0] <= 500.0 and a.get_ylim()[1] >= 630.0  # both panels' paths inside
    labels = {t.get_text() for t in fig.legends[0].get_texts()}
    assert {"trial 1", "trial 2", "drawn (marker on the paper)", "tool path, marker lifted"} <= labels
    # a trial has one colour in both panels
    col = {ax: {to_rgba(ln.get_color()) for ln in ax.get_lines()} for ax in (a, b)}
    assert col[a] < col[b]
    plt.close(fig)


def test_modelled_trajectory_is_the_learned_dmps_reproduction_of_the_demo(tmp_path):
    """A DMP learned from a synthetic 8-D demonstration (x ramps, a known roll about the
    longitudinal axis, f_z a smooth bump): its reproduction, as the figures draw it, gives back
    the demonstration's x [mm], roll [deg] and f_z [N]."""
    from iakt_cli.dmp import DMPParams, fit_dmp
    from iakt_cli.model_file import save_model
    from iakt_cli.rotations import qmul
    from iakt_cli.runner.paper_b import model_trace

    dt = 0.002
    t = np.arange(0.0, 2.0 + dt / 2, dt)
    s = t / t[-1]
    x = 0.55 + 0.15 * (10 * s**3 - 15 * s**4 + 6 * s**5)
    roll = np.radians(0.5) * np.sin(np.pi * s)
    q_roll = np.column_stack([np.cos(roll / 2), np.sin(roll / 2), 0 * s, 0 * s])
    Q = qmul(q_roll, np.tile([0.0, 0.0, 1.0, 0.0], (len(s), 1)))  # tool down, then the roll
    fz = 30.0 * np.sin(np.pi * s) ** 2
    Y = np.column_stack([x, 0 * s, 0.1 + 0 * s, Q, fz])
    dims = ("x", "y", "z", "qw", "qx", "qy", "qz", "fz")
    dmp = fit_dmp([Y], dt, DMPParams(n_weights=100), dims)
    save_model(tmp_path / "model.json", dmp, [], aligned=False)
    tr = model_trace(tmp_path / "model.json")
    n = min(len(t), len(tr.t))
    assert tr.t[:n] == pytest.approx(t[:n], abs=1e-9)
    # the DMP's own fit error: about 1 % of the 150 mm stroke and 3 % of the 0.5 deg roll
    assert np.abs(tr.x_mm[:n] - x[:n] * 1e3).max() < 2.0
    assert np.abs(tr.angle_deg[:n] - np.degrees(roll[:n])).max() < 0.02
    assert np.abs(tr.fz[:n] - fz[:n]).max() < 1.0
    assert tr.fx is None and not tr.sets_range
