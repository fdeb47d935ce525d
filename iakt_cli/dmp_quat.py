"""Quaternion DMP (Ude, Nemec, Petric, Morimoto 2014): orientation as a unit quaternion, not as
four independent dimensions.

    tau * eta_dot = alpha_z * (beta_z * 2 log(g * conj(q)) - eta) + f(x)
    tau * q_dot   = 1/2 * eta * q                      (eta = tau * omega, world frame)
    f(x) = (sum_i psi_i(x) w_i / sum_i psi_i(x)) * x   (3-D weights)

``log`` maps a unit quaternion to the rotation vector's half (|log q| = angle / 2), so
``2 log(g * conj(q))`` is the rotation vector from ``q`` to ``g``. Phase, basis and tau follow
:mod:`iakt_cli.dmp` (tau = the demonstration's duration). Integration: the orientation is
advanced on the sphere by the exponential map; ``eta`` semi-implicitly with sub-steps small
enough for the stiff gains (``omega h <= 0.05``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from iakt_cli.dmp import DMPParams, _psi, basis
from iakt_cli.errors import ShapeError


def qmul(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Hamilton product of ``(..., 4)`` quaternions ``(w, x, y, z)``."""
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def qconj(q: NDArray[np.float64]) -> NDArray[np.float64]:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def qlog(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """``(..., 4)`` unit quaternions -> ``(..., 3)``; |result| = half the rotation angle."""
    v = q[..., 1:]
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    ang = np.arctan2(n, q[..., :1])
    return np.where(n > 1e-12, v / np.where(n > 1e-12, n, 1.0) * ang, v)


def qexp(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """Inverse of :func:`qlog`: ``(..., 3)`` -> unit quaternions ``(..., 4)``."""
    n = np.linalg.norm(r, axis=-1, keepdims=True)
    s = np.where(n > 1e-12, np.sin(n) / np.where(n > 1e-12, n, 1.0), 1.0)
    return np.concatenate([np.cos(n), r * s], axis=-1)


@dataclass(frozen=True)
class QuatDMP:
    """A learned quaternion DMP. weights ``(n_weights, 3)``; q0, goal ``(4,)``; eta0 ``(3,)``."""

    params: DMPParams
    weights: NDArray[np.float64]
    q0: NDArray[np.float64]
    goal: NDArray[np.float64]
    eta0: NDArray[np.float64]
    tau: float
    dt: float
    centres: NDArray[np.float64]
    widths: NDArray[np.float64]


def same_hemisphere(Q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Quaternions ``(n, 4)`` with signs flipped so each lies in its predecessor's hemisphere."""
    dots = np.einsum("ij,ij->i", Q[1:], Q[:-1])
    return Q * np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])[:, None]


def continuous(Q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit quaternions ``(n, 4)`` with signs flipped into one hemisphere along the sequence.

    :class:`ShapeError` for a zero quaternion (it is no orientation)."""
    n = np.linalg.norm(Q, axis=1, keepdims=True)
    if not np.all(n > 0):
        i = int(np.argmin(n[:, 0] > 0))
        raise ShapeError(f"orientation sample {i + 1} is a zero quaternion (qw = qx = qy = qz = 0)")
    return same_hemisphere(Q / n)


def fit_quat_dmp(demos: list[NDArray[np.float64]], dt: float, params: DMPParams = DMPParams()) -> QuatDMP:  # noqa: B008 (frozen)
    """Fit to quaternion demonstrations ``(n_k, 4)`` sampled every ``dt`` [s] (LWR)."""
    if not demos:
        raise ShapeError("no demonstrations to learn from")
    Qs = []
    for k, D in enumerate(demos):
        if D.ndim != 2 or D.shape[1] != 4 or D.shape[0] < params.n_weights:
            raise ShapeError(f"demo {k + 1} has shape {D.shape}, expected (n >= {params.n_weights}, 4)")
        Qs.append(continuous(np.asarray(D, dtype=np.float64)))
    q0 = Qs[0][0]
    goal = Qs[0][-1]
    taus = [dt * (Q.shape[0] - 1) for Q in Qs]
    tau = float(np.mean(taus))
    c, s = basis(params, tau)
    a, b = params.alpha_z, params.beta
    X, F = [], []
    for Q, T in zip(Qs, taus, strict=True):
        # angular velocity (world frame): omega = 2 q_dot conj(q), vector part
        Qd = np.gradient(Q, dt, axis=0)
        omega = 2.0 * qmul(Qd, qconj(Q))[:, 1:]
        eta = T * omega
        eta_d = np.gradient(eta, dt, axis=0)
        err = 2.0 * qlog(qmul(np.broadcast_to(goal, Q.shape), qconj(Q)))
        F.append(T * eta_d - a * (b * err - eta))
        X.append(params.x0 * np.exp(-params.alpha_x * np.arange(Q.shape[0]) * dt / T))
    x = np.concatenate(X)
    Ft = np.concatenate(F)
    P = _psi(x, c, s)
    num = P.T @ (x[:, None] * Ft)
    den = (P * (x * x)[:, None]).sum(axis=0)[:, None]
    W = np.where(den > 1e-12, num / np.where(den > 1e-12, den, 1.0), 0.0)
    eta0 = taus[0] * 2.0 * qmul(np.gradient(Qs[0], dt, axis=0)[0], qconj(Qs[0][0]))[1:]
    return QuatDMP(params, W, q0, goal, eta0, tau, dt, c, s)


def rollout_quat(
    dmp: QuatDMP,
    dt: float | None = None,
    duration: float | None = None,
    goal: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Open-loop rollout: ``t (n,)`` [s] and unit quaternions ``(n, 4)``."""
    dt = dmp.dt if dt is None else dt
    duration = dmp.tau if duration is None else duration
    g = dmp.goal if goal is None else np.asarray(goal, dtype=np.float64)
    p = dmp.params
    n = int(round(duration / dt)) + 1
    omega_n = np.sqrt(p.alpha_z * p.beta) / dmp.tau
    sub = max(1, int(np.ceil(omega_n * dt / 0.05)))
    h = dt / sub
    t = np.arange(n, dtype=np.float64) * dt
    Q = np.empty((n, 4))
    q = dmp.q0.copy()
    eta = dmp.eta0.copy()
    Q[0] = q
    for k in range(1, n):
        for j in range(sub):
            tt = (k - 1) * dt + (j + 0.5) * h
            x = p.x0 * np.exp(-p.alpha_x * tt / dmp.tau)
            psi = _psi(np.array([x]), dmp.centres, dmp.widths)[0]
            f = (psi @ dmp.weights) / max(psi.sum(), 1e-300) * x
            err = 2.0 * qlog(qmul(g, qconj(q)))
            eta = eta + h * (p.alpha_z * (p.beta * err - eta) + f) / dmp.tau
            q = qmul(qexp(0.5 * h * eta / dmp.tau), q)
        Q[k] = q / np.linalg.norm(q)
    return t, Q


class QuatRunner:
    """Online integration of a :class:`QuatDMP`, one control period per :meth:`step`; ``s`` in
    [0, 1] slows its clock like the positional runner's phase coupling."""

    def __init__(self, dmp: QuatDMP, dt: float) -> None:
        self.dmp, self.dt = dmp, dt
        p = dmp.params
        self.sub = max(1, int(np.ceil(np.sqrt(p.alpha_z * p.beta) / dmp.tau * dt / 0.05)))
        self.q = dmp.q0.copy()
        self.eta = dmp.eta0.copy()
        self.t = 0.0

    def step(self, s: float = 1.0) -> NDArray[np.float64]:
        d, p = self.dmp, self.dmp.params
        h = s * self.dt / self.sub
        for _ in range(self.sub if s > 0 else 0):
            x = p.x0 * np.exp(-p.alpha_x * (self.t + 0.5 * h) / d.tau)
            psi = _psi(np.array([x]), d.centres, d.widths)[0]
            f = (psi @ d.weights) / max(psi.sum(), 1e-300) * x
            err = 2.0 * qlog(qmul(d.goal, qconj(self.q)))
            self.eta = self.eta + h * (p.alpha_z * (p.beta * err - self.eta) + f) / d.tau
            self.q = qmul(qexp(0.5 * h * self.eta / d.tau), self.q)
            self.t += h
        self.q = self.q / np.linalg.norm(self.q)
        return self.q.copy()
