"""The simulated hand's visual correction against its exact integral (tip held still)."""

from dataclasses import replace

import numpy as np
import pytest

from iakt_cli.human.hand import SimulatedHand
from iakt_cli.human.plans import square_plan
from iakt_cli.human.profiles import EXPERT

DT = 0.001
CORNERS = np.array([[0.6, -0.05, 0.0], [0.5, -0.05, 0.0], [0.5, 0.05, 0.0], [0.6, 0.05, 0.0]])


def _hand():
    p = replace(EXPERT, noise_cv=0.0, noise_floor=0.0)
    hand = SimulatedHand(p, np.random.default_rng(0), apparent_mass=3.0, control_dt=DT)
    plan = square_plan(CORNERS, np.full(4, 1.5), dwell=0.25)
    hand.use_plan(plan)
    return hand, plan, p


def test_a_tip_left_short_of_a_corner_is_pulled_to_the_next_side():
    """Side 1 ends 13 mm short of corner 2: while the plan dwells there and aims at side 2, the
    eye sees the tip 13 mm across side 2's line and the offset integrates that error exactly,
    ``c_x = -n dt G (1 - d/|e|) |e|`` after n ticks (the tip held still). Aimed at the whole
    square instead, the tip sits on side 1 and no correction would come at all."""
    hand, plan, p = _hand()
    short = 0.013
    tip = np.array([0.5 + short, -0.05, 0.0])
    zero = np.zeros(3)
    t0 = float(plan.t_end[0]) + DT  # the dwell before side 2: stroke 1 is under way (or next)
    n = 200
    for i in range(n):
        hand.force(t0 + i * DT, tip, zero, zero)
    assert plan.stroke(t0 + (n - 1) * DT) == 1
    expect = -n * DT * p.correction_gain * (1.0 - p.deadband / short) * short
    assert hand.c[0] == pytest.approx(expect, rel=1e-9)
    assert hand.c[0] < -1e-3  # towards the corner, a millimetre and more
    assert hand.c[1] == pytest.approx(0.0, abs=1e-15)


def test_a_tip_on_the_side_being_drawn_needs_no_correction():
    """On side 1's line, mid-stroke, the lateral error is zero: nothing is integrated."""
    hand, plan, _ = _hand()
    t0 = float(plan.t_start[0]) + 0.5
    zero = np.zeros(3)
    for i in range(100):
        hand.force(t0 + i * DT, np.array([0.55, -0.05, 0.0]), zero, zero)
    assert np.all(hand.c == 0.0)


def test_across_line_is_the_perpendicular_from_the_line():
    """``p - e`` lies on the line through a, b and ``e`` is orthogonal to it (random lines and
    points against that definition); a stroke with no planar extent (a lift) has no deviation."""
    from iakt_cli.human.plans import across_line

    rng = np.random.default_rng(3)
    for _ in range(50):
        a, b, p = rng.normal(size=(3, 3))
        ex, ey = across_line(a, b, p)
        u = (b - a)[:2]
        foot = p[:2] - np.array([ex, ey])
        cross = u[0] * (foot - a[:2])[1] - u[1] * (foot - a[:2])[0]
        assert cross == pytest.approx(0.0, abs=1e-12)
        assert ex * u[0] + ey * u[1] == pytest.approx(0.0, abs=1e-12)
    a = np.array([0.3, 0.1, 0.0])
    assert across_line(a, a + [0.0, 0.0, 0.05], np.array([0.4, 0.2, 0.0])) == (0.0, 0.0)
