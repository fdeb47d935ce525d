"""The cutting model against hand calculations (PHYSICAL.md, "Wood planing")."""

from __future__ import annotations

import numpy as np
import pytest

from iakt_cli.tasks.cutting import (
    NORMAL_RATIO,
    RHO_REF,
    chip_force,
    chip_thickness,
    coulomb,
    edge_rows,
    normal_force,
    regularisation,
)
from iakt_cli.tasks.planing import CONTACT_X, PROJECTION
from iakt_cli.tasks.plank import NCOL, NROW, PLANK_WIDTH, lower_under_edge, make_plank, removed_between


def flat_plank(rho: float = RHO_REF):
    pk = make_plank(0, 0.45, 0.0)
    pk.surface[:] = 0.0
    pk.rho[:] = rho
    return pk


def test_chip_force_follows_the_formula():
    # 20 mm of edge in the wood, chip 0.1 mm, pine at the reference density:
    # parallel = 20 mm x (0.4 N/mm + 14 N/mm^2 x 0.1 mm) = 36 N, normal = 0.3 x 36 N = 10.8 N
    # into the wood
    pk = flat_plank()
    h = np.full(NROW, 1e-4)
    Fc = chip_force(h, pk.wy, np.ones(NROW))
    assert Fc == pytest.approx(36.0, rel=1e-9)
    assert normal_force(-Fc) == pytest.approx(-10.8, rel=1e-9)
    assert normal_force(Fc) == pytest.approx(-10.8, rel=1e-9)  # into the wood either way
    # denser wood scales it, a deeper chip adds K_C per metre of width, no chip no force
    assert chip_force(h, pk.wy, np.full(NROW, 1.1)) == pytest.approx(39.6, rel=1e-9)
    assert chip_force(np.full(NROW, 3e-4), pk.wy, np.ones(NROW)) == pytest.approx(92.0, rel=1e-9)
    assert chip_force(np.zeros(NROW), pk.wy, np.ones(NROW)) == 0.0
    # below the edge radius the ploughing force ramps in: 5 um -> 20 mm x (0.2 + 0.07) N/mm
    assert chip_force(np.full(NROW, 5e-6), pk.wy, np.ones(NROW)) == pytest.approx(5.4, rel=1e-9)
    assert NORMAL_RATIO * 36.0 == pytest.approx(10.8)


def test_regularised_sole_friction_is_a_stable_explicit_damper():
    # below v_reg the sole's friction is linear in speed with slope F / v_reg <= m / (2 dt)
    m, dt, F = 6.0, 0.002, 36.0
    v_reg = regularisation(F, dt, m)
    assert F / v_reg <= m / (2 * dt) + 1e-9
    f = coulomb(np.array([0.5 * v_reg, 0.0, 0.0]), 30.0, 0.3, v_reg)
    assert f[0] == pytest.approx(-0.3 * 30.0 * 0.5)  # half the Coulomb force at half v_reg
    assert coulomb(np.array([0.0, 2.0, 0.0]), 30.0, 0.3, v_reg)[1] == pytest.approx(-9.0)


def test_removed_volume_is_width_times_depth_times_distance():
    pk = flat_plank(rho=480.0)
    depth, x0, x1 = 1e-4, 0.50, 0.62  # edge 0.1 mm below the face, travelling 120 mm
    b = np.array([0.0, 1.0, 0.0])  # edge across the plank
    V = m = 0.0
    x_prev = x0
    for x in np.linspace(x0, x1, 301)[1:]:  # steps of 0.4 mm, as a 500 Hz tick at 0.2 m/s
        xr, zr = edge_rows(np.array([x, 0.0, -depth]), b, 0.02, pk.y_rows)
        c_lo = int(np.floor((x_prev - pk.near) / pk.dx)) + 1
        c_hi = int(np.floor((x - pk.near) / pk.dx))
        dV, dm = lower_under_edge(pk.surface, pk.rho, pk.wx, pk.wy, c_lo, c_hi, zr)
        V, m, x_prev = V + dV, m + dm, x
    expect = PLANK_WIDTH * depth * (x1 - x0)
    assert abs(V - expect) <= PLANK_WIDTH * depth * pk.dx  # one grid column of tolerance
    assert m == pytest.approx(480.0 * V, rel=1e-12)
    before = np.zeros((NROW, NCOL))
    assert removed_between(before, pk.surface, pk)[0] == pytest.approx(V, rel=1e-12)
    # the chip ahead of the edge is the depth below the uncut face
    h, _ = chip_thickness(
        pk.surface, pk.near, pk.dx, *edge_rows(np.array([0.7, 0.0, -depth]), b, 0.02, pk.y_rows)
    )
    assert h == pytest.approx(np.full(NROW, depth))


def test_a_tilted_sole_lifts_the_edge_out_of_the_cut():
    # heel on the face, sole tilted toe-up by theta about the heel: the edge (d from the heel
    # along the sole, PROJECTION below it) sits at z = d sin(theta) - p cos(theta)
    pk = flat_plank()
    d = CONTACT_X[0]  # the edge is at the sole's middle, the heel d behind it
    b = np.array([0.0, 1.0, 0.0])
    for theta, cuts in ((0.0, True), (0.5 * PROJECTION / d, True), (2.0 * PROJECTION / d, False)):
        z = d * np.sin(theta) - PROJECTION * np.cos(theta)
        xr, zr = edge_rows(np.array([0.6, 0.0, z]), b, 0.02, pk.y_rows)
        h, _ = chip_thickness(pk.surface, pk.near, pk.dx, xr, zr)
        dV, _ = lower_under_edge(pk.surface.copy(), pk.rho, pk.wx, pk.wy, 140, 160, zr)
        assert (h.max() > 0) == cuts and (dV > 0) == cuts
    # ~0.05 deg over a 0.1 m lever lifts a 0.1 mm edge out (PHYSICAL.md)
    assert 0.1 * np.sin(np.deg2rad(0.06)) > PROJECTION


def test_plank_is_drawn_from_the_seed():
    a, b, c = make_plank(3, 0.45, 0.0), make_plank(3, 0.45, 0.0), make_plank(4, 0.45, 0.0)
    assert np.array_equal(a.surface, b.surface) and np.array_equal(a.rho, b.rho)
    assert not np.array_equal(a.surface, c.surface)
    assert 450.0 * 0.7 < a.rho.min() and a.rho.max() < 550.0 * 1.3
    assert np.abs(a.surface).max() < 1e-3  # "slight" unevenness and twist: below a millimetre
