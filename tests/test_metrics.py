"""Metrics against exact truths."""

from __future__ import annotations

import math

import numpy as np
import pytest

from iakt_cli.metrics import polyline_distance, quat_angle, template_distance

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
