"""Kinematics of the three-finger writing hand on a 3-DoF translational wrist.

Fingers F0, F1, F2 hang from the wrist point at angles ``2π i / 3`` on a circle of ``base_radius``
(world frame, z up). Finger ``i`` flexes in the vertical plane through the hand axis: with
``u`` its outward radial unit vector and ``w = ẑ × u`` its joint axis, a link at absolute angle
``φ`` points along ``d(φ) = −cos φ ẑ − sin φ u`` (``φ = 0`` straight down, positive inward).
MPP is at the finger base with ``φ1 = q_MPP``; DIP at the end of the proximal link with
``φ2 = q_MPP + q_DIP``. The distal link ends at ``E``; the pad sphere centre is
``C = E + (pad_thickness − pad_radius) n(φ2)`` with ``n(φ) = sin φ ẑ − cos φ u`` the inward pad
normal, and the pad frame has columns ``[n, d, −w]`` (matching :func:`tactile.taxel_layout`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softact.config import require

FINGER_NAMES = ("F0", "F1", "F2")


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis with broadcasting (faster than ``np.cross`` for small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


@dataclass(kw_only=True, frozen=True)
class HandConfig:
    """Geometry, joint limits and joint dynamics of the writing hand."""

    base_radius: float = 0.025
    """Radius of the circle of finger bases around the wrist point, m."""
    proximal_length: float = 0.040
    """MPP-to-DIP link length, m."""
    distal_length: float = 0.025
    """DIP-to-distal-end length, m."""
    pad_thickness: float = 0.004
    """Distance from the distal link axis to the pad apex along the pad normal, m."""
    q_lower: tuple[float, float] = (-0.3, -1.0)
    """Lower limits of (MPP, DIP), rad (same for every finger)."""
    q_upper: tuple[float, float] = (1.2, 0.8)
    """Upper limits of (MPP, DIP), rad."""
    v_max: float = 0.25
    """Maximum joint target velocity, rad/s (action ±1 moves the target by ``v_max·dt``). The paper
    gives no value; at 1 rad/s random exploration ejected the pen within ~9 policy steps (the
    pads' PD stiffness is ~10 kN/m), at 0.25 rad/s typical episodes last tens of steps."""
    kp: tuple[float, float, float, float, float, float] = (26.27, 24.27, 49.32, 25.25, 49.92, 24.51)
    """PD position gains per joint (F0_MPP, F0_DIP, F1_MPP, F1_DIP, F2_MPP, F2_DIP), N·m/rad (Table C2)."""
    kd: tuple[float, float, float, float, float, float] = (2.37, 2.00, 3.96, 2.00, 3.59, 1.87)
    """Joint damping per joint, N·m·s/rad (Table C2)."""
    joint_inertia: float = 0.01
    """Joint inertia including reflected rotor inertia, kg·m² (as in :class:`sysid.SysIdConfig`)."""

    def __post_init__(self) -> None:
        for name in ("base_radius", "proximal_length", "distal_length", "pad_thickness", "v_max", "joint_inertia"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        require(all(lo < hi for lo, hi in zip(self.q_lower, self.q_upper)), "q_lower", f"must be below q_upper {self.q_upper}")
        require(all(k > 0 for k in self.kp), "kp", f"gains must be > 0 N·m/rad, got {self.kp}")
        require(all(k >= 0 for k in self.kd), "kd", f"damping must be >= 0 N·m·s/rad, got {self.kd}")

    @property
    def lower(self) -> np.ndarray:
        """``(3, 2)`` joint lower limits, rad."""
        return np.tile(np.asarray(self.q_lower, float), (3, 1))

    @property
    def upper(self) -> np.ndarray:
        """``(3, 2)`` joint upper limits, rad."""
        return np.tile(np.asarray(self.q_upper, float), (3, 1))


def finger_axes() -> tuple[np.ndarray, np.ndarray]:
    """Outward radial ``u`` and joint axis ``w = ẑ × u`` of each finger, each ``(3, 3)``."""
    th = 2 * np.pi * np.arange(3) / 3
    u = np.stack([np.cos(th), np.sin(th), np.zeros(3)], axis=-1)
    w = np.stack([-np.sin(th), np.cos(th), np.zeros(3)], axis=-1)
    return u, w


def link_dir(phi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``d(φ) = −cos φ ẑ − sin φ u`` for ``phi (..., 3)`` and ``u (3, 3)``: ``(..., 3, 3)``."""
    z = np.array([0.0, 0.0, 1.0])
    return -np.cos(phi)[..., None] * z - np.sin(phi)[..., None] * u


def pad_normal(phi: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``n(φ) = sin φ ẑ − cos φ u``, ``(..., 3, 3)``."""
    z = np.array([0.0, 0.0, 1.0])
    return np.sin(phi)[..., None] * z - np.cos(phi)[..., None] * u


@dataclass(frozen=True)
class HandPose:
    """Forward kinematics of all fingers (leading batch ``(E,)``).

    Attributes:
        mpp, dip: ``(E, 3, 3)`` joint positions, m. pad_rot: ``(E, 3, 3, 3)`` pad frames
        (columns n, d, −w). pad_centre: ``(E, 3, 3)`` pad sphere centres, m.
    """

    mpp: np.ndarray
    dip: np.ndarray
    pad_rot: np.ndarray
    pad_centre: np.ndarray


def forward_kinematics(cfg: HandConfig, wrist: np.ndarray, q: np.ndarray, pad_radius: float) -> HandPose:
    """Joint and pad frames for wrist positions ``(E, 3)`` and joint angles ``q (E, 3, 2)`` rad."""
    u, w = finger_axes()
    mpp = wrist[:, None, :] + cfg.base_radius * u
    phi1 = q[..., 0]
    phi2 = q[..., 0] + q[..., 1]
    dip = mpp + cfg.proximal_length * link_dir(phi1, u)
    d2 = link_dir(phi2, u)
    n2 = pad_normal(phi2, u)
    end = dip + cfg.distal_length * d2
    centre = end + (cfg.pad_thickness - pad_radius) * n2
    rot = np.stack([n2, d2, -np.broadcast_to(w, n2.shape)], axis=-1)
    return HandPose(mpp=mpp, dip=dip, pad_rot=rot, pad_centre=centre)


def grasp_angles(cfg: HandConfig, inward_reach: float, distal_angle: float, pad_radius: float) -> np.ndarray:
    """Joint angles ``(2,)`` placing the pad point with horizontal inward normal at ``inward_reach``.

    Args:
        inward_reach: Horizontal distance from the finger base towards the hand axis, m.
        distal_angle: Absolute distal-link angle ``φ2``, rad.
        pad_radius: Pad sphere radius, m.

    Raises:
        ValueError: The reach is outside the proximal link's range.
    """
    rest = inward_reach - cfg.distal_length * np.sin(distal_angle) - (cfg.pad_thickness - pad_radius) * np.cos(distal_angle) - pad_radius
    s = rest / cfg.proximal_length
    if abs(s) > 1:
        raise ValueError(f"inward reach {inward_reach} m is outside the finger's workspace")
    q1 = float(np.arcsin(s))
    return np.array([q1, distal_angle - q1])


def grasp_drop(cfg: HandConfig, q: np.ndarray, pad_radius: float) -> float:
    """Height of the finger base above the pad point with horizontal normal, m, for angles ``(2,)``."""
    phi2 = q[0] + q[1]
    return float(cfg.proximal_length * np.cos(q[0]) + cfg.distal_length * np.cos(phi2) - (cfg.pad_thickness - pad_radius) * np.sin(phi2))


def joint_torques(pose: HandPose, force: np.ndarray, moment: np.ndarray) -> np.ndarray:
    """Joint torques ``(E, 3, 2)`` N·m from the total force ``(E, 3, 3)`` N on each distal link and its moment about the world origin ``(E, 3, 3)`` N·m."""
    _, w = finger_axes()
    t1 = ((moment - cross(pose.mpp, force)) * w).sum(-1)
    t2 = ((moment - cross(pose.dip, force)) * w).sum(-1)
    return np.stack([t1, t2], axis=-1)


def point_velocity(pose: HandPose, qd: np.ndarray, wrist_vel: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Velocity ``(E, 3, K, 3)`` m/s of distal-link points given joint rates ``(E, 3, 2)`` and wrist velocity ``(E, 3)``."""
    _, w = finger_axes()
    wv = w[None, :, None, :]
    v = wrist_vel[:, None, None, :] + qd[..., 0, None, None] * cross(wv, points - pose.mpp[:, :, None, :])
    return v + qd[..., 1, None, None] * cross(wv, points - pose.dip[:, :, None, :])
