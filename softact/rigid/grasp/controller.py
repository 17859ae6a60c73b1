"""The blended position/force controller of Sauser et al. (2012), Eqs. 8–9.

``λ = exp(-½ (θ̂ − θ)ᵀ Σ̂_θθ⁻¹ (θ̂ − θ))`` (Eq. 8) blends a joint PID on ``e_θ = θ̂ − θ`` with a
per-digit force PD plus feed-forward on ``e_s = ŝ − s``::

    u = (1 − λ)(κθp e_θ + κθd ė_θ + κθi ∫e_θ) + λ M (κsc ŝ + κsp e_s + κsd ė_s)     (Eq. 9)

``M`` (N_θ × N_s) is 1 where motor ``i`` sits on the digit carrying sensor ``j``. As on the iCub the
gains act on joint errors in degrees and produce a motor command in current-like units; the plant
maps it to torque (see :class:`~softact.rigid.grasp.sim.SimConfig.motor_gain`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softact.config import require
from softact.errors import InputError


@dataclass(kw_only=True, frozen=True)
class ControllerGains:
    """Gains of Eq. 9 (paper footnote 12); joint errors in degrees, pressures in sensor units."""

    kp_theta: float = 60.0
    """Position proportional gain, command units per degree."""
    kd_theta: float = 7.0
    """Position derivative gain, command units per (degree/s)."""
    ki_theta: float = 2.0
    """Position integral gain, command units per (degree·s)."""
    kc_s: float = 30.0
    """Force feed-forward gain on the target pressure ŝ, command units per sensor unit."""
    kp_s: float = 25.0
    """Force proportional gain on e_s, command units per sensor unit."""
    kd_s: float = 5.0
    """Force derivative gain on ė_s, command units per (sensor unit/s)."""
    integral_limit: float = 20.0
    """Anti-windup bound on each joint's error integral, degree·s."""
    derivative_filter: float = 0.05
    """Time constant of the first-order low-pass on both error derivatives, s (0 = raw difference)."""

    def __post_init__(self) -> None:
        for name in ("kp_theta", "kd_theta", "ki_theta", "kc_s", "kp_s", "kd_s", "integral_limit", "derivative_filter"):
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")


def digit_motor_map(digit_of_joint: np.ndarray, n_sensors: int) -> np.ndarray:
    """``M[i, j] = 1`` iff joint ``i`` is on the digit of sensor ``j``.

    Args:
        digit_of_joint: ``(N_θ,)`` digit index of every motor.
        n_sensors: Number of fingertip sensors (one per digit, indexed like the digits).
    """
    d = np.asarray(digit_of_joint, dtype=int)
    return (d[:, None] == np.arange(n_sensors)[None, :]).astype(float)


def blend_factor(theta_hat: np.ndarray, theta: np.ndarray, sigma_theta: np.ndarray) -> float:
    """Eq. 8: ``λ`` from the pose error weighted by the inverse conditional covariance (rad)."""
    e = np.asarray(theta_hat, dtype=float) - np.asarray(theta, dtype=float)
    try:
        m2 = float(e @ np.linalg.solve(sigma_theta, e))
    except np.linalg.LinAlgError as exc:
        raise InputError(f"blend_factor: Σ̂_θθ is singular ({exc})") from exc
    return float(np.exp(-0.5 * max(m2, 0.0)))


class BlendedController:
    """Stateful Eq. 9 controller (integral and previous errors for the derivatives).

    Args:
        gains: The six gains and the anti-windup bound.
        motor_map: ``M``, ``(N_θ, N_s)``.
        dt: Control period, s.
    """

    def __init__(self, gains: ControllerGains, motor_map: np.ndarray, dt: float) -> None:
        if dt <= 0:
            raise InputError(f"BlendedController: dt must be > 0 s, got {dt}")
        self.gains = gains
        self.M = np.asarray(motor_map, dtype=float)
        self.dt = float(dt)
        self.reset()

    def reset(self) -> None:
        """Clear the integral and derivative memories."""
        n_th = self.M.shape[0]
        self._int = np.zeros(n_th)
        self._prev_eth: np.ndarray | None = None
        self._prev_es: np.ndarray | None = None
        self._de_th = np.zeros(n_th)
        self._de_s = np.zeros(self.M.shape[1])

    def __call__(
        self, theta_hat: np.ndarray, s_hat: np.ndarray, theta: np.ndarray, s: np.ndarray, lam: float
    ) -> np.ndarray:
        """One control step.

        Args:
            theta_hat: Target pose, rad ``(N_θ,)``.
            s_hat: Target pressures, sensor units ``(N_s,)``.
            theta: Measured pose, rad.
            s: Measured pressures, sensor units.
            lam: Blend factor λ in [0, 1] (Eq. 8).

        Returns:
            Motor command ``u`` ``(N_θ,)`` (positive closes the joint).
        """
        g = self.gains
        e_th = np.rad2deg(np.asarray(theta_hat) - np.asarray(theta))
        e_s = np.asarray(s_hat, dtype=float) - np.asarray(s, dtype=float)
        raw_th = np.zeros_like(e_th) if self._prev_eth is None else (e_th - self._prev_eth) / self.dt
        raw_s = np.zeros_like(e_s) if self._prev_es is None else (e_s - self._prev_es) / self.dt
        a = self.dt / (self.dt + g.derivative_filter)
        self._de_th = self._de_th + a * (raw_th - self._de_th)
        self._de_s = self._de_s + a * (raw_s - self._de_s)
        de_th, de_s = self._de_th, self._de_s
        self._int = np.clip(self._int + e_th * self.dt, -g.integral_limit, g.integral_limit)
        self._prev_eth, self._prev_es = e_th, e_s
        pid = g.kp_theta * e_th + g.kd_theta * de_th + g.ki_theta * self._int
        force = self.M @ (g.kc_s * np.asarray(s_hat, dtype=float) + g.kp_s * e_s + g.kd_s * de_s)
        return (1.0 - lam) * pid + lam * force
