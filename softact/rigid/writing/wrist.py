"""Arm–hand collaboration: a compliant wrist holding the pen-tip force and following the target.

The wrist is velocity-commanded in translation. Vertically it is an admittance controller,
``v_z = −k_a (f_th − f)`` clipped to ``v_z_max`` (too little force → it descends; too much → it
rises; below ``contact_force`` it approaches at ``approach_speed``), where ``f`` is the estimator's ``f_ext`` (full method) or the wrist force sensor
(Compliant SP, which has no extrinsic perception). In the full method it also translates in the
plane when the target leaves the fingers' workspace (a disc of ``workspace_radius`` under the
wrist), back towards the target at up to ``v_xy_max``; optionally (``tip_tolerance``) also when the
estimated tip is farther from the target than the fingers correct at full gain, and with the target
velocity fed forward while either applies (``xy_feedforward``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from softact.config import require

WristMode = Literal["fixed", "compliant", "full"]


@dataclass(kw_only=True, frozen=True)
class WristConfig:
    """Wrist controller gains and limits."""

    force_target: float = 0.5
    """Pen-tip normal force to hold, N (``f_th``)."""
    admittance: float = 0.004
    """Vertical admittance gain in contact, (m/s)/N (kept small: the grasp and paper are stiff)."""
    v_z_max: float = 0.01
    """Vertical speed limit, m/s."""
    approach_speed: float = 0.012
    """Descent speed while the measured force is below ``contact_force``, m/s."""
    contact_force: float = 0.05
    """Force below which the tip is taken to be off the paper, N."""
    touch_force: float = 0.25
    """Force reading at which the tip counts as having touched the paper (switching the descent below
    ``contact_force`` to ``reapproach_speed``), N. Higher than ``contact_force``: while the fingers
    move in the air the estimate strays above 0.05 N, and a wrist that took that for a touch crept
    down at 2 mm/s (NumPy backend, scripted controller: 53 % of steps in contact instead of 84 %)."""
    reapproach_speed: float = 0.002
    """Descent speed below ``contact_force`` once the tip has touched the paper in this episode, m/s
    (the admittance speed at zero force, ``admittance·force_target``). At ``approach_speed`` a lost
    contact was followed by a 0.6 mm descent per 50 ms step against a paper compliance of 0.16 mm at
    0.5 N: the tip bounced on and off the paper every other step for up to 100 steps (Newton
    backend, scripted controller)."""
    workspace_radius: float = 0.006
    """Radius of the fingers' workspace on the plane around the wrist axis, m: beyond it the wrist
    translates towards the target. ``configs/writing_newton_bc.yaml`` sets the scripted controller's
    tip-offset bound (``max_tip_offset``, 2.5 mm), the disc the fingers may actually put the tip in;
    at the default 6 mm the target sat 2.5–6.5 mm from the wrist axis for most of a 3–6 mm circle,
    out of the fingers' reach."""
    v_xy_max: float = 0.02
    """Planar speed limit, m/s."""
    xy_gain: float = 4.0
    """Planar gain on the distance outside the workspace, 1/s."""
    tip_tolerance: float = 0.0
    """Estimated tip error beyond which the wrist also translates, m (0: off). The planar motion then
    adds ``xy_gain`` times the part of ``‖x_tg − x̂_ext‖`` beyond this, towards the target: the
    wrist takes over what the fingers leave. Set it to the error at which the finger controller's
    request saturates (``max_step / k_p`` of :class:`~softact.rigid.writing.scripted.ScriptedConfig`,
    2 mm): below it the fingers correct the error at their full gain, above it they cannot do more
    per step. Only the estimator's tip ``x̂_ext`` enters, never the true tip."""
    xy_feedforward: float = 0.0
    """Weight of the target velocity added to the planar motion while the target is outside the
    workspace or the tip error beyond ``tip_tolerance`` (0: off). Without it the wrist trails a
    moving target by ``v_tg / xy_gain`` (1.4 mm on a 6 mm circle at 4/s) beyond the workspace."""
    sensor_noise: float = 0.02
    """Standard deviation of the wrist force sensor noise (Compliant SP), N."""
    sensor_time_constant: float = 0.1
    """Low-pass time constant of the wrist force sensor, s."""

    def __post_init__(self) -> None:
        for n in ("force_target", "admittance", "v_z_max", "approach_speed", "reapproach_speed", "touch_force", "contact_force", "workspace_radius", "v_xy_max", "xy_gain", "sensor_time_constant"):
            require(getattr(self, n) > 0, n, f"must be > 0, got {getattr(self, n)}")
        require(self.tip_tolerance >= 0, "tip_tolerance", f"must be >= 0 m, got {self.tip_tolerance}")
        require(self.xy_feedforward >= 0, "xy_feedforward", f"must be >= 0, got {self.xy_feedforward}")
        require(self.sensor_noise >= 0, "sensor_noise", f"must be >= 0 N, got {self.sensor_noise}")


def vertical_velocity(cfg: WristConfig, force: np.ndarray, touched: np.ndarray | None = None) -> np.ndarray:
    """Admittance ``v_z (E,)`` m/s from the measured or estimated tip force ``(E,)`` N.

    Off contact (``force < contact_force``) the wrist descends at ``approach_speed``, or at
    ``reapproach_speed`` where ``touched`` (``(E,)`` bool: the reading has reached ``touch_force`` in this
    episode, see the environment).
    """
    v = np.clip(-cfg.admittance * (cfg.force_target - force), -cfg.v_z_max, cfg.v_z_max)
    off = -cfg.approach_speed if touched is None else np.where(touched, -cfg.reapproach_speed, -cfg.approach_speed)
    return np.where(force < cfg.contact_force, off, v)


def planar_velocity(cfg: WristConfig, wrist_xy: np.ndarray, target_xy: np.ndarray, target_vel: np.ndarray | None = None,
                    tip_xy: np.ndarray | None = None) -> np.ndarray:
    """Planar wrist velocity ``(E, 2)`` m/s keeping the target within the fingers' reach.

    ``v = k·dz(x_tg − x_w, r_w) + k·dz(x_tg − x̂_ext, r_tip) + k_ff·v_tg`` (the feed-forward only
    where one of the two deadband terms is active), clipped to ``v_xy_max`` in norm, with
    ``dz(e, r) = e·max(‖e‖ − r, 0)/‖e‖``, ``k`` = ``xy_gain``, ``r_w`` = ``workspace_radius`` and
    ``r_tip`` = ``tip_tolerance`` (the tip term only when it is > 0 and ``tip_xy`` is given).

    Args:
        cfg: Gains and limits.
        wrist_xy: ``(E, 2)`` wrist axis on the plane, m.
        target_xy: ``(E, 2)`` target, m.
        target_vel: ``(E, 2)`` target velocity, m/s (for ``xy_feedforward``).
        tip_xy: ``(E, 2)`` estimated pen tip ``x̂_ext``, m (for ``tip_tolerance``).
    """
    v, active = _deadband(target_xy - wrist_xy, cfg.workspace_radius, cfg.xy_gain)
    if cfg.tip_tolerance > 0 and tip_xy is not None:
        v_tip, active_tip = _deadband(target_xy - tip_xy, cfg.tip_tolerance, cfg.xy_gain)
        v, active = v + v_tip, active | active_tip
    if cfg.xy_feedforward > 0 and target_vel is not None:
        v = v + np.where(active[:, None], cfg.xy_feedforward * target_vel, 0.0)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v * np.minimum(1.0, cfg.v_xy_max / np.maximum(n, 1e-12))


def _deadband(d: np.ndarray, radius: float, gain: float) -> tuple[np.ndarray, np.ndarray]:
    """``gain`` times the part of ``d (E, 2)`` beyond ``radius`` (along ``d``), and where that part is non-zero."""
    dist = np.linalg.norm(d, axis=-1)
    excess = np.maximum(dist - radius, 0.0)
    return d / np.maximum(dist, 1e-12)[:, None] * (gain * excess)[:, None], excess > 0


class WristForceSensor:
    """Low-passed, noisy wrist force reading of the tip force (for Compliant SP).

    The arm's force sensor sees the pen's weight and the pads' forces; this model returns the
    tip force it implies, filtered with ``sensor_time_constant`` and with Gaussian noise.
    """

    def __init__(self, cfg: WristConfig, num_envs: int) -> None:
        self.cfg = cfg
        self.value = np.zeros(num_envs)

    def reset(self, mask: np.ndarray) -> None:
        """Zero the filter where ``mask``."""
        self.value[mask] = 0.0

    def update(self, true_force: np.ndarray, dt: float, rng: np.random.Generator) -> np.ndarray:
        """Filter one reading ``(E,)`` N over a step ``dt`` s and return the sensor value."""
        alpha = dt / (self.cfg.sensor_time_constant + dt)
        noisy = true_force + self.cfg.sensor_noise * rng.standard_normal(true_force.shape)
        self.value = self.value + alpha * (noisy - self.value)
        return self.value
