"""Metrics against exact truths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iakt_cli.rotations import quat_angle
from iakt_cli.tasks.square_metrics import polyline_distance, template_distance

SQ = np.array([[0.6, -0.05, 0.0], [0.5, -0.05, 0.0], [0.5, 0.05, 0.0], [0.6, 0.05, 0.0]])


def perimeter(corners, n_per_side):
    C = np.vstack([corners, corners[:1]])
    pts = [
        a + (b - a) * s
        for a, b in zip(C[:-1], C[1:], strict=True)
        for s in (np.arange(n_per_side) + 0.5) / n_per_side
    ]
    return np.array(pts)


def test_perfect_square_is_zero():
    d = template_distance(perimeter(SQ, 1000), SQ)
    assert d["mean"] == pytest.approx(0.0, abs=1e-9) and d["max"] == pytest.approx(0.0, abs=1e-9)


def test_square_enlarged_by_2mm():
    """Along the template's sides the distance is 2 mm; on the 2 mm that stick out beyond each
    corner it is sqrt(2^2 + u^2), so the mean over the perimeter is
    (100 * 2 + 2 * I) / 104 with I = int_0^2 sqrt(4 + u^2) du = 2 sqrt 2 + 2 ln(1 + sqrt 2)."""
    c = SQ.mean(axis=0)
    big = c + (SQ - c) * (0.104 / 0.100)
    d = template_distance(perimeter(big, 20000), SQ)
    integral = 2 * math.sqrt(2) + 2 * math.log(1 + math.sqrt(2))
    assert d["mean"] == pytest.approx((200 + 2 * integral) / 104, abs=1e-4)
    # the sample nearest a corner lies half a step (0.0026 mm) from it: 0.707 x that below the max
    assert d["max"] == pytest.approx(2 * math.sqrt(2), abs=2.5e-3)
    side = perimeter(big, 20000)
    mid = np.abs(side[:, 1]) < 0.049  # points along the x-sides within the template's extent
    mid &= np.abs(side[:, 0] - 0.55) > 0.051
    np.testing.assert_allclose(polyline_distance(side[mid], SQ) * 1e3, 2.0, atol=1e-9)


def test_planar_distance_ignores_height_and_handles_closure():
    P = np.array([[0.6, -0.05, 0.01], [0.55, -0.05, 0.02]])
    np.testing.assert_allclose(polyline_distance(P, SQ), 0.0, atol=1e-12)
    # the closing side (upper-left to upper-right) counts
    assert polyline_distance(np.array([[0.6, 0.0, 0.0]]), SQ)[0] == pytest.approx(0.0, abs=1e-12)
    assert polyline_distance(np.array([[0.6, 0.0, 0.0]]), SQ, closed=False)[0] == pytest.approx(0.05)


def test_quat_angle():
    q1 = np.array([[1.0, 0, 0, 0]])
    th = 0.3
    q2 = np.array([[np.cos(th / 2), 0, np.sin(th / 2), 0]])
    assert quat_angle(q1, q2)[0] == pytest.approx(th)
    assert quat_angle(q1, -q2)[0] == pytest.approx(th)  # sign-invariant


# --- whole-path metrics (issue 8, item 6) -------------------------------------------------------

SIDE_MM = 100.0


def dense(vertices, step=0.5e-3):
    """Samples along the polyline through ``vertices`` at about ``step`` [m], every vertex included."""
    V = np.asarray(vertices, dtype=float)
    out = [V[:1]]
    for a, b in zip(V[:-1], V[1:], strict=True):
        m = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (b - a) * (np.arange(1, m + 1) / m)[:, None])
    return np.vstack(out)


def closed(C):
    return np.vstack([C, C[:1]])


def enlarged(by_m):
    c = SQ.mean(axis=0)
    return c + (SQ - c) * ((0.1 + 2 * by_m) / 0.1)


def test_whole_path_arc_length_mean_of_square_enlarged_by_2mm():
    """Each side of the 104 mm path is 2 mm off the template for 100 mm and sqrt(4 + u^2) mm off
    on its 2 mm overhangs: mean = (200 + 2 I) / 104, I = int_0^2 sqrt(4 + u^2) du
    = 2 sqrt 2 + 2 ln(1 + sqrt 2); mean square = (400 + 2 * 32/3) / 104."""
    from iakt_cli.tasks.square_metrics import template_distance_mm

    I = 2 * math.sqrt(2) + 2 * math.log(1 + math.sqrt(2))  # noqa: E741
    mean = (200 + 2 * I) / 104
    sd = math.sqrt((400 + 64 / 3) / 104 - mean**2)
    for P in (closed(enlarged(0.002)), dense(closed(enlarged(0.002)), 3e-3)):  # 5 vertices, or sampled
        d = template_distance_mm(P, SQ)
        assert d["mean"] == pytest.approx(mean, abs=1e-5)
        assert d["sd"] == pytest.approx(sd, abs=1e-5)
        assert d["max"] == pytest.approx(2 * math.sqrt(2), abs=1e-9)  # the path's corners
        assert d["path_length_mm"] == pytest.approx(416.0, abs=1e-9)


def test_arc_length_weighting_ignores_holds_and_sampling():
    """A 5 s hold at the path's worst point and uneven sampling change the sample mean, not the
    arc-length mean."""
    from iakt_cli.tasks.square_metrics import template_distance_mm

    V = closed(enlarged(0.002))
    P = dense(V)
    rng = np.random.default_rng(0)
    sides = [  # each side sampled at 40 random arc positions, then its end corner
        np.vstack([a + (b - a) * np.sort(rng.uniform(0, 1, 40))[:, None], b[None]])
        for a, b in zip(V[:-1], V[1:], strict=True)
    ]
    uneven = np.vstack([V[:1], *sides])
    held = np.vstack([P[:1].repeat(5000, axis=0), P])
    ref = template_distance_mm(P, SQ)["mean"]
    assert template_distance_mm(held, SQ)["mean"] == pytest.approx(ref, abs=1e-9)
    assert template_distance_mm(uneven, SQ)["mean"] == pytest.approx(ref, abs=1e-6)
    assert template_distance(held, SQ)["mean"] > ref + 0.5  # the sample mean sees the hold


def rounded_offset(by_m, n_arc=200):
    """The square's outer offset at ``by_m``: every point is exactly ``by_m`` from the template."""
    c = SQ.mean(axis=0)
    pts = []
    for j in range(4):
        a, b = SQ[j], SQ[(j + 1) % 4]
        u = (b - a) / np.linalg.norm(b - a)
        n = np.array([u[1], -u[0], 0.0])
        if np.dot(n, a - c) < 0:
            n = -n
        pts.append(dense([a + by_m * n, b + by_m * n]))
        nn = SQ[(j + 2) % 4] - b
        n2 = np.array([nn[1], -nn[0], 0.0]) / np.linalg.norm(nn)
        if np.dot(n2, b - c) < 0:
            n2 = -n2
        th0, th1 = np.arctan2(n[1], n[0]), np.arctan2(n2[1], n2[0])
        dth = (th1 - th0 + np.pi) % (2 * np.pi) - np.pi
        th = th0 + dth * np.arange(n_arc + 1) / n_arc
        pts.append(b + by_m * np.column_stack([np.cos(th), np.sin(th), 0 * th]))
    return np.vstack(pts)


def test_constant_offset_path_has_that_distance_everywhere():
    from iakt_cli.tasks.square_metrics import hausdorff_mm, template_distance_mm

    P = rounded_offset(0.002)
    d = template_distance_mm(P, SQ)
    assert d["mean"] == pytest.approx(2.0, abs=1e-4) and d["sd"] == pytest.approx(0.0, abs=1e-2)
    assert d["max"] == pytest.approx(2.0, abs=1e-9)
    assert d["path_length_mm"] == pytest.approx(400 + 2 * math.pi * 2, abs=1e-3)
    h = hausdorff_mm(P, SQ)
    assert h["path_to_template"] == pytest.approx(2.0, abs=1e-9)
    assert h["template_to_path"] == pytest.approx(2.0, abs=0.2e-3 / 2 * 1e3 + 1e-6)


def test_hausdorff_of_enlarged_square_and_of_a_missing_side():
    from iakt_cli.tasks.square_metrics import STEP_M, hausdorff_mm

    h = hausdorff_mm(closed(enlarged(0.002)), SQ)
    assert h["path_to_template"] == pytest.approx(2 * math.sqrt(2), abs=1e-9)
    assert h["template_to_path"] == pytest.approx(2.0, abs=STEP_M * 1e3)
    assert h["hausdorff"] == pytest.approx(2 * math.sqrt(2), abs=1e-9)
    three = SQ  # sides 1-3 only: the middle of side 4 is 50 mm from both of its (drawn) corners
    h = hausdorff_mm(three, SQ)
    assert h["path_to_template"] == pytest.approx(0.0, abs=1e-9)
    assert h["template_to_path"] == pytest.approx(50.0, abs=STEP_M * 1e3)


def square_path(step=0.5e-3):
    """The template's perimeter from corner 0 round to corner 0, sampled, with each sample's side."""
    P = dense(closed(SQ), step)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(P[:, :2], axis=0), axis=1))] * 1e3  # [mm]
    return P, s


def test_coverage_of_a_square_with_one_side_lifted_is_three_quarters():
    from iakt_cli.tasks.square_metrics import coverage

    P, s = square_path()
    drawing = s <= 300 + 1e-9
    c = coverage(P, drawing, SQ)
    assert c["coverage"] == pytest.approx(0.75, abs=1e-12)
    assert c["not_drawn_mm"] == pytest.approx(100.0, abs=1e-9)
    assert c["largest_gap_mm"] == pytest.approx(100.0, abs=1e-9)
    assert c["template_length_mm"] == pytest.approx(400.0, abs=1e-9)
    assert c["n_drawn"] == int(drawing.sum()) and c["drawn_fraction"] == pytest.approx(drawing.mean())
    assert c["lifted_mean_mm"] == pytest.approx(0.0, abs=1e-12)  # lifted, but right on the line
    assert coverage(P, np.ones(len(P), bool), SQ)["coverage"] == pytest.approx(1.0, abs=1e-12)


def test_coverage_sees_a_short_gap_and_the_lifted_distance_separately():
    """A 15 mm lift is not bridged by the 10 mm radius; the lifted stretch, 3 mm outside the
    template, gives a lifted distance of exactly 3 mm."""
    from iakt_cli.tasks.square_metrics import coverage

    P, s = square_path()
    lifted = (s > 140) & (s < 155)  # on side 2, which runs along x = 0.5
    assert np.all(np.abs(P[lifted, 0] - 0.5) < 1e-12)
    P = P.copy()
    P[lifted, 0] -= 0.003  # 3 mm outwards
    c = coverage(P, ~lifted, SQ)
    assert c["coverage"] == pytest.approx(385 / 400, abs=1e-9)
    assert c["largest_gap_mm"] == pytest.approx(15.0, abs=1e-9)
    assert c["lifted_mean_mm"] == pytest.approx(3.0, abs=1e-9) and c["lifted_max_mm"] == pytest.approx(3.0)


def test_coverage_radius_separates_near_and_far_lines():
    from iakt_cli.tasks.square_metrics import coverage

    for by, expect in ((0.008, 1.0), (0.012, 0.0)):
        P = dense(closed(enlarged(by)))
        assert coverage(P, np.ones(len(P), bool), SQ)["coverage"] == pytest.approx(expect, abs=1e-9)


def corner_path(shape, size_m):
    """A closed path round the square starting mid side 1, each corner either rounded with
    radius ``size_m`` (tangent to both sides) or chamfered from ``size_m`` before to ``size_m``
    after the corner."""
    pts = [(SQ[0] + SQ[1]) / 2]
    for j in (1, 2, 3, 0):
        c, prev, nxt = SQ[j], SQ[j - 1], SQ[(j + 1) % 4]
        u = (c - prev) / np.linalg.norm(c - prev)
        w = (nxt - c) / np.linalg.norm(nxt - c)
        if shape == "round":
            phi = np.linspace(0, np.pi / 2, 201)  # a vertex at phi = 45 deg
            arc = c - size_m * u + size_m * np.sin(phi)[:, None] * u + size_m * (1 - np.cos(phi))[:, None] * w
            pts.extend(arc)
        else:
            pts.extend([c - size_m * u, c + size_m * w])
    pts.append((SQ[0] + SQ[1]) / 2)
    return dense(pts)


def test_rounded_corner_cut_and_turn_onset():
    """Radius r: the cut is r (sqrt 2 - 1); the heading is 15 deg off at phi = 15 deg, that is
    r (1 - sin 15 deg) before the corner."""
    from iakt_cli.tasks.square_metrics import HEADING_STEP_M, corner_metrics

    for r in (0.005, 0.012):
        cm = corner_metrics(corner_path("round", r), SQ)
        assert len(cm) == 4
        for row in cm:
            assert row["cut_mm"] == pytest.approx(r * (math.sqrt(2) - 1) * 1e3, abs=1e-9)
            onset = r * (1 - math.sin(math.radians(15))) * 1e3
            assert row["turn_onset_mm"] == pytest.approx(onset, abs=HEADING_STEP_M * 1e3)


def test_chamfered_corner_turns_a_known_distance_early():
    from iakt_cli.tasks.square_metrics import HEADING_STEP_M, corner_metrics

    for a in (0.004, 0.020):
        for row in corner_metrics(corner_path("chamfer", a), SQ):
            assert row["turn_onset_mm"] == pytest.approx(a * 1e3, abs=HEADING_STEP_M * 1e3)
            assert row["cut_mm"] == pytest.approx(a / math.sqrt(2) * 1e3, abs=1e-9)


def test_corner_cut_uses_the_drawn_path_and_skips_the_start_corner():
    """Traversed from corner 0 round to corner 0: corner 0 is where the path starts and ends (no
    passage); the marker lifted within 5 mm of corner 2 puts its cut at 5 mm."""
    from iakt_cli.tasks.square_metrics import HEADING_STEP_M, corner_metrics

    P, s = square_path()
    drawing = np.abs(s - 200) >= 5 - 1e-9
    cm = corner_metrics(P, SQ, drawing)
    assert cm[0]["cut_mm"] is None and cm[0]["turn_onset_mm"] is None and "note" in cm[0]
    assert cm[1]["cut_mm"] == pytest.approx(0.0, abs=1e-12)
    assert cm[2]["cut_mm"] == pytest.approx(5.0, abs=1e-9)
    for row in cm[1:]:  # a sharp turn right at the corner (within one heading chord)
        assert row["turn_onset_mm"] == pytest.approx(0.0, abs=HEADING_STEP_M * 1e3)


def test_old_contact_metric_keeps_only_contact_samples():
    from iakt_cli.tasks.square_metrics import template_distance_contact_mm

    P, s = square_path()
    contact = s < 200
    P = P.copy()
    side3 = (s > 205) & (s < 295)
    P[~contact & side3, 1] += 0.005  # side 3 runs along y = 0.05: 5 mm outside, off the paper
    d = template_distance_contact_mm(P, SQ, contact)
    assert d["mean"] == pytest.approx(0.0, abs=1e-12) and d["n"] == int(contact.sum())
    assert d["fraction"] == pytest.approx(contact.mean())


def test_turn_onset_counts_from_the_last_stretch_along_the_side():
    """A 60 mm chamfer at corner 1 rejoins side 2 only 40 mm before corner 2, which is then
    chamfered at 10 mm: corner 2's onset is 10 mm, not the 45 mm where its visit begins on the
    slanted line; corner 1's visit begins on its chamfer, so its onset cannot be had."""
    from iakt_cli.tasks.square_metrics import HEADING_STEP_M, corner_metrics

    u = [(SQ[(j + 1) % 4] - SQ[j]) / 0.1 for j in range(4)]  # side j runs from corner j along u[j]
    pts = [SQ[0] + 0.01 * u[0], SQ[1] - 0.06 * u[0], SQ[1] + 0.06 * u[1]]
    pts += [SQ[2] - 0.01 * u[1], SQ[2] + 0.01 * u[2], SQ[3] - 0.01 * u[2], SQ[3] + 0.01 * u[3]]
    pts += [SQ[0] - 0.02 * u[3]]
    cm = corner_metrics(dense(pts), SQ)
    assert cm[2]["turn_onset_mm"] == pytest.approx(10.0, abs=HEADING_STEP_M * 1e3)
    assert cm[3]["turn_onset_mm"] == pytest.approx(10.0, abs=HEADING_STEP_M * 1e3)
    assert cm[1]["turn_onset_mm"] is None and "never runs within 15 deg" in cm[1]["note"]
    assert cm[1]["cut_mm"] == pytest.approx(60 / math.sqrt(2), abs=1e-9)


def test_the_compiled_projection_is_the_array_expressions():
    # the point-by-point projection against the array expressions it stands for, on random
    # polylines with zero-length sides, points on vertices and NaN (every metric rests on it):
    # the same within 1e-12 relative (+1e-300 absolute), NaN where they give NaN
    from iakt_cli.tasks.square_metrics import _project, _project_numpy

    rng = np.random.default_rng(3)
    bad = 0
    for trial in range(1500):
        n, m = int(rng.integers(1, 40)), int(rng.integers(2, 7))
        P = rng.standard_normal((n, 2)) * 10.0 ** rng.integers(-4, 2)
        V = rng.standard_normal((m, 2)) * 10.0 ** rng.integers(-4, 2)
        if trial % 5 == 0:
            V[1] = V[0]
        if trial % 7 == 0:
            P[0] = V[rng.integers(0, m)]
        if trial % 11 == 0:
            P[-1, 0] = np.nan
        for a, b in zip(_project(P, V), _project_numpy(P, V), strict=True):
            bad += not np.allclose(a, b, rtol=1e-12, atol=1e-300, equal_nan=True)
    assert bad == 0
