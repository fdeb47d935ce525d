"""Pose, Jacobian and inverse kinematics on the MuJoCo model (thin wrappers, arrays out)."""

from __future__ import annotations

import mujoco
import numpy as np
from numpy.typing import NDArray

from iakt_cli.errors import UsageError
from iakt_cli.rotations import orientation_error


def site_pose(
    model: mujoco.MjModel, data: mujoco.MjData, site: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position ``(3,)`` [m] and rotation matrix ``(3, 3)`` of a site (world frame)."""
    return data.site_xpos[site].copy(), data.site_xmat[site].reshape(3, 3).copy()


def site_jacobian(
    model: mujoco.MjModel, data: mujoco.MjData, site: int, out: NDArray[np.float64] | None = None
) -> NDArray[np.float64]:
    """Geometric Jacobian ``(6, nv)``: rows 0-2 linear [m/rad], rows 3-5 angular [1]."""
    J = np.zeros((6, model.nv)) if out is None else out
    mujoco.mj_jacSite(model, data, J[:3], J[3:], site)
    return J


def solve_ik(
    model: mujoco.MjModel,
    site: int,
    x_target: NDArray[np.float64],
    R_target: NDArray[np.float64],
    q_seed: NDArray[np.float64],
    tol: float = 1e-6,
    max_iter: int = 500,
) -> NDArray[np.float64]:
    """Damped least-squares IK for a site pose; the seed's posture resolves the redundancy.

    Raises :class:`UsageError` when the pose is out of reach (does not converge within limits).
    """
    data = mujoco.MjData(model)
    q = q_seed.astype(np.float64).copy()
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    J = np.zeros((6, model.nv))
    for _ in range(max_iter):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        x, R = site_pose(model, data, site)
        e = np.concatenate([x_target - x, orientation_error(np.ascontiguousarray(R_target), R)])
        if np.linalg.norm(e) < tol:
            return q
        site_jacobian(model, data, site, J)
        lam = 1e-4
        dq = J.T @ np.linalg.solve(J @ J.T + lam * np.eye(6), e)
        # posture term in the null space keeps the elbow near the seed
        N = np.eye(model.nv) - np.linalg.pinv(J) @ J
        dq += N @ (0.05 * (q_seed - q))
        q = np.clip(q + np.clip(dq, -0.2, 0.2), lo, hi)
    raise UsageError(
        f"pose {np.round(x_target, 4).tolist()} is outside the robot's workspace (IK did not converge)"
    )


def operational_inertia(
    model: mujoco.MjModel, data: mujoco.MjData, J: NDArray[np.float64]
) -> NDArray[np.float64]:
    """``Lambda = (J M^-1 J^T)^-1`` ``(6, 6)`` for the current configuration (needs mj_forward
    or mj_step1 state)."""
    X = np.zeros((6, model.nv))
    mujoco.mj_solveM(model, data, X, np.ascontiguousarray(J))  # rows: X_k = M^-1 J_k
    return np.asarray(np.linalg.inv(J @ X.T), dtype=np.float64)
