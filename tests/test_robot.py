"""The LWR4+ model against its published kinematics and mass data."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from iakt_cli.robot import lwr4
from iakt_cli.robot.kinematics import operational_inertia, site_jacobian
from iakt_cli.robot.scene import build_scene
from iakt_cli.rotations import orientation_error
from iakt_cli.tasks.square import SquareTask


def axis_rot(axis, q):
    """Rodrigues rotation about a unit axis."""
    a = np.asarray(axis, dtype=float)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(q) * K + (1 - np.cos(q)) * K @ K


def reference_fk(q):
    """Flange pose from the published offsets alone (PHYSICAL.md), independent of the MJCF."""
    offsets = [0.11, 0.2005, 0.20, 0.20, 0.20, 0.19, 0.0]
    axes = [(0, 0, 1), (0, -1, 0), (0, 0, 1), (0, 1, 0), (0, 0, 1), (0, -1, 0), (0, 0, 1)]
    R, p = np.eye(3), np.zeros(3)
    for d, ax, qi in zip(offsets, axes, q, strict=True):
        p = p + R @ np.array([0, 0, d])
        R = R @ axis_rot(ax, qi)
    return p + R @ np.array([0, 0, 0.078]), R


@pytest.fixture(scope="module")
def scene():
    return build_scene(SquareTask().scene(), hand_mass=0.0)


def test_height_at_zero_is_published_value(scene):
    d = mujoco.MjData(scene.model)
    mujoco.mj_forward(scene.model, d)
    assert d.site("flange").xpos[2] == pytest.approx(1.1785, abs=1e-9)
    assert reference_fk(np.zeros(7))[0][2] == pytest.approx(1.1785, abs=1e-12)


def test_fk_matches_independent_computation(scene):
    m = scene.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    lim = np.deg2rad(lwr4.POS_LIMIT_DEG)
    for _ in range(50):
        q = rng.uniform(-lim, lim)
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        p_ref, R_ref = reference_fk(q)
        assert np.linalg.norm(d.site("flange").xpos - p_ref) < 1e-4  # < 0.1 mm
        np.testing.assert_allclose(d.site("flange").xmat.reshape(3, 3), R_ref, atol=1e-9)


def test_jacobian_matches_finite_differences(scene):
    m = scene.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    tcp = m.site("tcp").id
    q = rng.uniform(-1, 1, 7)
    d.qpos[:] = q
    mujoco.mj_forward(m, d)
    J = site_jacobian(m, d, tcp)
    x0, R0 = d.site_xpos[tcp].copy(), d.site_xmat[tcp].reshape(3, 3).copy()
    h = 1e-6
    for i in range(7):
        d.qpos[:] = q
        d.qpos[i] += h
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose((d.site_xpos[tcp] - x0) / h, J[:3, i], atol=1e-5)
        w = -orientation_error(R0, d.site_xmat[tcp].reshape(3, 3).copy()) / h
        np.testing.assert_allclose(w, J[3:, i], atol=1e-5)


def test_masses_limits_and_friction_are_the_published_ones(scene):
    m = scene.model
    for i, mass in enumerate(lwr4.LINK_MASS):
        assert m.body(f"link{i + 1}").mass[0] == pytest.approx(mass)
    np.testing.assert_allclose(np.rad2deg(m.jnt_range[:, 1]), lwr4.POS_LIMIT_DEG)
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 1], lwr4.TORQUE_LIMIT)
    # residual friction inside the 0.5-2 Nm range a user feels (PHYSICAL.md)
    assert np.all((m.dof_frictionloss >= 0.5) & (m.dof_frictionloss <= 2.0))
    assert sum(lwr4.LINK_MASS) == pytest.approx(12.415, abs=1e-3)


def test_inertias_physically_valid(scene):
    m = scene.model
    for b in range(1, m.nbody):
        inertia = m.body_inertia[b]
        if m.body_mass[b] > 1e-3:
            assert np.all(inertia > 0)
            assert inertia[0] + inertia[1] >= inertia[2] - 1e-12
            assert inertia[1] + inertia[2] >= inertia[0] - 1e-12  # triangle rule


def test_apparent_mass_in_published_range():
    """Apparent mass at the tool tip with the orientation locked (as in gravity/VTD mode):
    PHYSICAL.md's computed estimate is 2-7 kg with rotors and tool, anisotropic by 2-3x.

    In the drawing plane (x, y) both values lie in that range; along the vertical, at the
    square's 0.6 m reach, the model gives ~8 kg (7.4 kg without rotor inertia), above the
    estimate: the posture, not the armature, sets it."""
    from iakt_cli.experiments.workcell import make_workcell

    cell = make_workcell(SquareTask(), 0.0, "tool")
    m = cell.scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = cell.q_start
    mujoco.mj_forward(m, d)
    lam = operational_inertia(m, d, site_jacobian(m, d, cell.tcp))
    plane = np.linalg.eigvalsh(lam[:2, :2])
    assert 2.0 <= plane.min() and plane.max() <= 7.0, plane
    w = np.linalg.eigvalsh(lam[:3, :3])
    assert 2.0 <= w.max() / w.min() <= 3.0, w
