"""Pose, Jacobian and inverse kinematics on the MuJoCo model (thin wrappers, arrays out)."""

from __future__ import annotations

import mujoco
import numba
import numpy as np
from numpy.typing import NDArray

from iakt_cli.errors import UsageError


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


@numba.njit(cache=True)
def mat_to_quat(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternion ``(w, x, y, z)`` of a rotation matrix ``(3, 3)`` (Shepperd's method)."""
    q = np.empty(4)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0.0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q[0] = 0.25 * s
        q[1] = (R[2, 1] - R[1, 2]) / s
        q[2] = (R[0, 2] - R[2, 0]) / s
        q[3] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = 0.25 * s
        q[2] = (R[0, 1] + R[1, 0]) / s
        q[3] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[0] = (R[0, 2] - R[2, 0]) / s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = 0.25 * s
        q[3] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[0] = (R[1, 0] - R[0, 1]) / s
        q[1] = (R[0, 2] + R[2, 0]) / s
        q[2] = (R[1, 2] + R[2, 1]) / s
        q[3] = 0.25 * s
    return q / np.sqrt(np.sum(q * q))


@numba.njit(cache=True)
def orientation_error(R_des: NDArray[np.float64], R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vector ``(3,)`` [rad] (world frame) that turns ``R`` into ``R_des``."""
    q = mat_to_quat(R_des @ R.T)
    if q[0] < 0.0:
        q = -q
    s = np.sqrt(q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if s < 1e-12:
        return 2.0 * q[1:]
    return q[1:] / s * (2.0 * np.arctan2(s, q[0]))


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
