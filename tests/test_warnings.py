"""No multi-line numpy RuntimeWarnings on stderr (issue 12, item 17): the seven inputs that printed
them, each now either works (with the right result) or fails with one line and exit 2."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest
from test_cli import one_line_error, write_demo_csv

from iakt_cli.errors import ShapeError
from iakt_cli.rotations import quat_angle
from iakt_cli.tasks.square_metrics import polyline_distance

TRI = "0.5,0,0;0.6,0,0;0.6,0.1,0"


@pytest.fixture
def no_runtime_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        yield


def brute_distance(P: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Distance of each point to a closed polyline by dense sampling of its segments."""
    C = np.vstack([corners, corners[:1]])[:, :2]
    s = np.linspace(0.0, 1.0, 20001)[:, None]
    pts = np.vstack([A + s * (B - A) for A, B in zip(C[:-1], C[1:], strict=True)])
    return np.linalg.norm(P[:, None, :2] - pts[None], axis=2).min(axis=1)


@pytest.mark.parametrize(
    "corners",
    [
        [[0.5, 0, 0], [0.6, 0, 0], [0.6, 0.1, 0], [0.5, 0, 0]],  # closed by hand: zero-length last side
        [[0.5, 0, 0], [0.5, 0, 0], [0.6, 0.1, 0]],  # a repeated corner
        [[0.55, 0, 0]] * 3,  # a point
    ],
)
def test_degenerate_templates_measure_without_warnings(no_runtime_warnings, corners):
    P = np.random.default_rng(3).uniform([0.45, -0.05, 0], [0.65, 0.15, 0], size=(40, 3))
    C = np.asarray(corners, dtype=np.float64)
    np.testing.assert_allclose(polyline_distance(P, C), brute_distance(P, C), atol=1e-5)


def test_zero_quaternion_is_an_error_not_nan(no_runtime_warnings):
    Q = np.array([[1.0, 0, 0, 0], [0.0, 0, 0, 0]])
    with pytest.raises(ShapeError, match="sample 2 is a zero quaternion"):
        quat_angle(Q, Q)
    ang = quat_angle(np.array([[1.0, 0, 0, 0]]), np.array([[np.cos(0.3), np.sin(0.3), 0, 0]]))
    assert ang[0] == pytest.approx(0.6, abs=1e-12)


def test_the_seven_inputs_via_the_cli(cli, tmp_path, no_runtime_warnings):
    a = write_demo_csv(tmp_path / "a.csv", 300, 1.0, 0)
    df = pd.read_csv(a)
    df[["qw", "qx", "qy", "qz"]] = 0.0
    zq = tmp_path / "zq.csv"
    df.to_csv(zq, index=False)
    m = str(tmp_path / "m.json")
    # a template closed by hand is accepted (the template is closed anyway): finite distances
    code, out, err = cli("evaluate", str(a), "--template", TRI + ";0.5,0,0", "--json")
    assert code == 0, err
    assert all(ln.startswith("note: ") for ln in err.splitlines()), err  # notes, no warnings
    assert "NaN" not in out
    # repeated neighbouring corners leave no polygon: refused with one line
    for tmpl in ("0.5,0,0;0.5,0,0;0.6,0.1,0", "0.55,0,0;0.55,0,0;0.55,0,0"):
        one_line_error(*cli("evaluate", str(a), "--template", tmpl)[::2], "neighbours apart")
    # refused with one line
    # evaluate goes on over a batch: the log's RMSE is refused in a one-line note, no warnings
    code, _out, err = cli("evaluate", str(zq), "--template", TRI, "--reference", str(zq))
    notes = [ln for ln in err.splitlines() if "zero quaternion" in ln]
    assert code == 0 and len(notes) == 1 and notes[0].startswith("note: ") and "Warning" not in err, err
    one_line_error(*cli("learn", str(zq), "--out", m, "--n-weights", "20")[::2], "zero quaternion")
    one_line_error(
        *cli("learn", str(a), "--out", m, "--n-weights", "20", "--alpha-z", "1e200")[::2], "alpha-z"
    )
    one_line_error(*cli("learn", str(a), "--out", m, "--n-weights", "20", "--alpha-x", "1e5")[::2], "alpha-x")
