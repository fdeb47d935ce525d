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
    from iakt_cli.procedures.workcell import make_workcell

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


# PHYSICAL.md: Jubien, Gautier, Janot 2014's identified motor-side friction, typed in again here
# (independent of lwr4.py's copy); the residual at the default fraction 0.10 is 10 % of it with
# the Coulomb part floored at 0.5 Nm (the low end of the 0.5-2 Nm a user feels, est.).
COULOMB_PUBLISHED = (11.9, 11.5, 8.98, 8.35, 8.31, 4.72, 6.04)  # [Nm]
VISCOUS_PUBLISHED = (14.4, 15.3, 6.55, 11.0, 4.29, 2.26, 1.6)  # [Nm s/rad]


@pytest.mark.parametrize("f", [0.0, 0.05, 0.10, 0.20, 1.0])
def test_residual_friction_is_the_fraction_of_the_identified_values(f):
    """dof_frictionloss = max(floor, f x Coulomb) with the floor 0.5 Nm at f = 0.10, scaled with
    f (0 at f = 0: the frictionless arm); dof_damping = f x viscous. The MJCF writes 4
    significant digits: rel 5e-4."""
    m = build_scene(SquareTask().scene(), hand_mass=0.0, friction_fraction=f).model
    floor = 0.5 * f / 0.10
    want = [max(floor, f * c) for c in COULOMB_PUBLISHED]
    np.testing.assert_allclose(m.dof_frictionloss[:7], want, rtol=5e-4, atol=0.0)
    np.testing.assert_allclose(m.dof_damping[:7], [f * v for v in VISCOUS_PUBLISHED], rtol=5e-4, atol=0.0)
    if f == 0.0:
        assert not m.dof_frictionloss[:7].any() and not m.dof_damping[:7].any()


def test_the_default_model_is_the_fraction_010_model():
    """The default arm is unchanged by making the fraction a parameter: same compiled XML."""
    from iakt_cli.robot.scene import scene_xml

    ts = SquareTask().scene()
    assert scene_xml(ts, 1.0, "tool") == scene_xml(ts, 1.0, "tool", 0.10)
    assert 'frictionloss="0.5"' in scene_xml(ts, 1.0, "tool")  # J6: 0.472 Nm floored


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_friction_holds_a_push_below_its_threshold_and_frictionless_does_not(axis):
    """Gravity compensation, tool in the air, a constant push F along ``axis`` at the TCP of half
    the threshold below which the default's joint friction holds it statically: every joint's
    load |(J_v^T F)_j| below its frictionloss (the J^T relation; at most what the coupling's
    allowance ``joint_friction_at_tcp`` says friction can hold, by the triangle inequality).

    Frictionless (fraction 0) the push accelerates the tool (F / Lambda: tens of mm in 1 s). With
    the default MuJoCo's dry friction is soft: below the threshold a joint creeps at a speed
    proportional to its load instead of sticking (here 0.4-5 mm/s), so the claim is that it holds
    the tool at least 10x better than the frictionless arm, at a creep, not an acceleration."""
    from iakt_cli.controller import ControllerConfig
    from iakt_cli.coupling import joint_friction_at_tcp
    from iakt_cli.procedures.workcell import RobotHook, controller_for, make_workcell
    from iakt_cli.robot.ft import FTSensor
    from iakt_cli.sim import Hook, Simulation

    def push(cell, F, q0):
        class Push(Hook):
            def before_step(self, sim):
                d = sim.data
                tool = sim.model.body("tool").id
                d.xfrc_applied[:] = 0.0
                d.xfrc_applied[tool, :3] = F
                d.xfrc_applied[tool, 3:] = np.cross(d.site_xpos[cell.tcp] - d.xipos[tool], F)

        xs = []

        class Rec(Hook):
            def after_step(self, sim):
                xs.append(sim.data.site_xpos[cell.tcp].copy())

        m = cell.scene.model
        ctrl = controller_for(cell, ControllerConfig(mode="gravity"), 0.0)
        robot = RobotHook(cell, ctrl, FTSensor(m, cell.scene.tool, None, noise=False))
        sim = Simulation(m, 0.001, [Push(), robot, Rec()])
        sim.reset(q0)
        sim.run(1.0)
        return np.array(xs)

    default = make_workcell(SquareTask(), 0.0, "tool")
    free = make_workcell(SquareTask(), 0.0, "tool", friction_fraction=0.0)
    q0 = default.ik(default.task.surface_point(default.task.template[0, :2]) + np.array([0.0, 0.0, 0.08]))
    m = default.scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    J = site_jacobian(m, d, default.tcp)[:, :7]
    fl = m.dof_frictionloss[:7].copy()
    u = np.eye(3)[axis]
    load = np.abs(J[:3].T @ u)  # joint torques per newton along u
    F_hold = float(np.min(fl[load > 0] / load[load > 0]))
    assert 0.0 < F_hold <= joint_friction_at_tcp(np.ascontiguousarray(J), fl) + 1e-9
    F = 0.5 * F_hold * u
    x_free = push(free, F, q0)
    x_def = push(default, F, q0)
    moved_free = (x_free[-1] - x_free[0]) @ u
    moved_def = abs((x_def[-1] - x_def[0]) @ u)
    assert moved_free > 0.03, moved_free  # > 30 mm along the push
    assert moved_def < 0.1 * moved_free, (moved_def, moved_free)
    v_end = np.linalg.norm(x_def[-1] - x_def[-101]) / 0.1  # [m/s] over the last 0.1 s
    assert v_end < 0.01, v_end  # creeping (< 10 mm/s), not accelerating
