"""PD-tracked finger joint: ``I q̈ = Kp (q* − q) − Kd q̇ + τ_ext``, integrated implicitly in the PD terms.

Shared by the writing simulator and by joint-gain identification, so gains identified with
:mod:`softact.rigid.writing.sysid` mean the same thing in the environment.
"""

from __future__ import annotations

import numpy as np


def pd_joint_step(
    q: np.ndarray,
    qd: np.ndarray,
    target: np.ndarray,
    kp: np.ndarray | float,
    kd: np.ndarray | float,
    inertia: np.ndarray | float,
    dt: float,
    tau_ext: np.ndarray | float = 0.0,
) -> tuple[np.ndarray, np.ndarray]:
    """One step of the PD joint, implicit (backward Euler) in the PD terms, explicit in ``tau_ext``.

    Args:
        q, qd: Joint angle (rad) and rate (rad/s), any broadcastable shape.
        target: Commanded angle ``q*``, rad.
        kp: Position gain, N·m/rad. kd: joint damping, N·m·s/rad. inertia: kg·m².
        dt: Step, s.
        tau_ext: External torque (contacts), N·m.

    Returns:
        ``(q_next, qd_next)``. Stable for any positive gains and step.
    """
    qd_next = (inertia * qd + dt * (kp * (target - q) + tau_ext)) / (inertia + dt * kd + dt * dt * kp)
    return q + dt * qd_next, qd_next


def simulate_joint(
    targets: np.ndarray, q0: np.ndarray, kp: np.ndarray, kd: np.ndarray, inertia: float, dt: float, substeps: int = 1
) -> np.ndarray:
    """Joint angles under a sequence of held targets, batched over candidate gains.

    Args:
        targets: ``(T,)`` commanded angle at each sample, rad (held over a sample interval).
        q0: Initial angle, rad (broadcast against the gains).
        kp, kd: ``(P,)`` candidate gains (N·m/rad, N·m·s/rad).
        inertia: Joint inertia, kg·m².
        dt: Sample interval, s.
        substeps: Integration steps per sample.

    Returns:
        ``(T, P)`` angles at each sample (the first row is ``q0``).
    """
    kp = np.atleast_1d(np.asarray(kp, float))
    kd = np.atleast_1d(np.asarray(kd, float))
    q = np.broadcast_to(np.asarray(q0, float), kp.shape).copy()
    qd = np.zeros_like(q)
    out = np.empty((targets.shape[0], q.size))
    h = dt / substeps
    out[0] = q
    for t in range(1, targets.shape[0]):
        for _ in range(substeps):
            q, qd = pd_joint_step(q, qd, targets[t - 1], kp, kd, inertia, h)
        out[t] = q
    return out
