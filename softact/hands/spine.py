"""Quasi-static spine model of a soft multi-finger hand (analytic kinematics and Jacobian).

Each finger is the capsule spine of the FEM finger without the soft body: ``num_capsules``
capsules of ``capsule_length`` along the finger axis, the base capsule fixed, and a spherical
joint between adjacent capsules. A joint's two bending angles are its torques over the joint
stiffness (``θ = τ / k``: the spring equilibrium, no gravity, no contact), applied as a rotation
about the finger's local x axis, then about the rotated y axis. The fingertip is the distal end
of the last capsule plus ``tip_offset`` along its axis (the soft cap beyond the spine).

Finger ``i`` has its base on a circle of ``base_radius`` at angle ``2π i / N_f`` in the EE xy
plane and points along EE +z. Its local frame: x = inward-flexion axis (a positive ``τx`` curls
the finger toward the hand axis), y = radial outward, z = finger axis.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from softact.config import require


@dataclass(kw_only=True, frozen=True)
class SpineHandConfig:
    """Geometry and stiffness of the quasi-static spine hand."""

    num_fingers: int = 3
    """Number of robot fingers ``N_f`` on the circular base."""
    base_radius: float = 0.03
    """Radius of the circle of finger bases, m."""
    num_capsules: int = 8
    """Capsules per spine, the first one fixed (so ``num_capsules - 1`` actuated joints)."""
    capsule_length: float = 0.010
    """Length of one spine capsule, m."""
    tip_offset: float = 0.008
    """Distance from the end of the spine to the fingertip along the last capsule, m."""
    joint_stiffness: float = 0.2
    """Rotational stiffness of each spherical joint about each bending axis, N·m/rad."""
    torque_limit: float = 0.05
    """Symmetric bound on every bending torque, N·m."""

    def __post_init__(self) -> None:
        require(self.num_fingers >= 1, "num_fingers", f"must be >= 1, got {self.num_fingers}")
        require(self.num_capsules >= 2, "num_capsules", f"must be >= 2 (one fixed, one moving), got {self.num_capsules}")
        for name in ("base_radius", "tip_offset"):
            require(getattr(self, name) >= 0, name, f"must be >= 0 m, got {getattr(self, name)}")
        for name in ("capsule_length", "joint_stiffness", "torque_limit"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")


def _bend_rotations(theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local rotations of each joint from bending angles.

    Args:
        theta: ``(..., J, 2)`` angles about local x then y, rad.

    Returns:
        ``(Rx, RxRy)``, each ``(..., J, 3, 3)``.
    """
    cx, sx = np.cos(theta[..., 0]), np.sin(theta[..., 0])
    cy, sy = np.cos(theta[..., 1]), np.sin(theta[..., 1])
    zero, one = np.zeros_like(cx), np.ones_like(cx)
    rx = np.stack([one, zero, zero, zero, cx, -sx, zero, sx, cx], axis=-1).reshape(*cx.shape, 3, 3)
    # Rx @ Ry written out.
    rxry = np.stack(
        [cy, zero, sy, sx * sy, cx, -sx * cy, -cx * sy, sx, cx * cy], axis=-1
    ).reshape(*cx.shape, 3, 3)
    return rx, rxry


class QuasiStaticSpineHand:
    """:class:`~softact.hands.SoftHandModel` with joint angle = torque / stiffness.

    Args:
        config: Hand geometry and stiffness; defaults to :class:`SpineHandConfig()`.
    """

    def __init__(self, config: SpineHandConfig | None = None) -> None:
        self.config = config or SpineHandConfig()
        c = self.config
        self._num_joints = c.num_capsules - 1
        phi = 2.0 * np.pi * np.arange(c.num_fingers) / c.num_fingers
        self._base = np.stack([c.base_radius * np.cos(phi), c.base_radius * np.sin(phi), np.zeros_like(phi)], axis=-1)
        # Finger frames as columns [x, y, z]: x = inward flexion axis, y = radial, z = EE z.
        frames = np.zeros((c.num_fingers, 3, 3))
        frames[:, :, 0] = np.stack([np.sin(phi), -np.cos(phi), np.zeros_like(phi)], axis=-1)
        frames[:, :, 1] = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
        frames[:, 2, 2] = 1.0
        self._frames = frames
        # Distal end of the fixed base capsule = position of joint 1.
        self._joint1 = self._base + c.capsule_length * frames[:, :, 2]

    # -- SoftHandModel -------------------------------------------------------------------
    @property
    def num_fingers(self) -> int:
        """Number of robot fingers ``N_f``."""
        return self.config.num_fingers

    @property
    def actuation_dim(self) -> int:
        """Two bending torques per actuated joint: ``2 (num_capsules - 1)``."""
        return 2 * self._num_joints

    @property
    def base_positions(self) -> np.ndarray:
        """Finger base centres, ``(N_f, 3)``, m, EE frame."""
        return self._base.copy()

    @property
    def finger_frames(self) -> np.ndarray:
        """Rest orientation of each finger's base as rotation matrices, ``(N_f, 3, 3)``."""
        return self._frames.copy()

    def actuation_limits(self) -> tuple[np.ndarray, np.ndarray]:
        """``(lower, upper)``, each ``(N_f, A)``, N·m."""
        hi = np.full((self.num_fingers, self.actuation_dim), self.config.torque_limit)
        return -hi, hi

    def rest_actuation(self) -> np.ndarray:
        """Zero torque, ``(N_f, A)``."""
        return np.zeros((self.num_fingers, self.actuation_dim))

    def fingertip_positions(self, actuation: np.ndarray) -> np.ndarray:
        """Fingertips at equilibrium, ``(..., N_f, A)`` N·m → ``(..., N_f, 3)`` m."""
        tip, _, _ = self._forward(self._check(actuation))
        return tip

    def fingertip_jacobian(self, actuation: np.ndarray) -> np.ndarray:
        """Analytic ``∂tip/∂τ``, ``(N_f, A)`` → ``(N_f, 3, A)``, m/(N·m)."""
        tip, jac = self.fingertip_positions_and_jacobian(actuation)
        return jac

    def fingertip_positions_and_jacobian(self, actuation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips ``(..., N_f, 3)`` and Jacobian ``(..., N_f, 3, A)`` from one forward pass."""
        tip, origins, axes = self._forward(self._check(actuation))
        # axes: (..., N_f, J, 2, 3) world bending axes; origins: (..., N_f, J, 3) joint positions.
        lever = tip[..., None, None, :] - origins[..., :, None, :]
        jac = np.cross(axes, lever) / self.config.joint_stiffness  # (..., N_f, J, 2, 3)
        jac = jac.reshape(*jac.shape[:-3], self.actuation_dim, 3)
        return tip, np.swapaxes(jac, -1, -2)

    def sample_workspace(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Fingertips for ``n`` uniform random actuations, ``(N_f, n, 3)``, m."""
        lo, hi = self.actuation_limits()
        tau = rng.uniform(lo, hi, size=(n, *lo.shape))
        return np.swapaxes(self.fingertip_positions(tau), 0, 1)

    # -- internals -----------------------------------------------------------------------
    def _check(self, actuation: np.ndarray) -> np.ndarray:
        a = np.asarray(actuation, dtype=float)
        if a.shape[-2:] != (self.num_fingers, self.actuation_dim):
            raise ValueError(
                f"actuation: expected shape (..., {self.num_fingers}, {self.actuation_dim}) (N·m), got {a.shape}"
            )
        return a

    def _forward(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.config
        theta = tau.reshape(*tau.shape[:-1], self._num_joints, 2) / c.joint_stiffness
        rx, rxry = _bend_rotations(theta)  # (..., N_f, J, 3, 3)
        batch = tau.shape[:-1]  # (..., N_f)
        rot = np.broadcast_to(self._frames, (*batch, 3, 3))
        pos = np.broadcast_to(self._joint1, (*batch, 3))
        origins = np.empty((*batch, self._num_joints, 3))
        axes = np.empty((*batch, self._num_joints, 2, 3))
        for j in range(self._num_joints):
            origins[..., j, :] = pos
            axes[..., j, 0, :] = rot[..., :, 0]
            axes[..., j, 1, :] = np.einsum("...ab,...b->...a", rot, rx[..., j, :, 1])
            rot = rot @ rxry[..., j, :, :]
            length = c.capsule_length + (c.tip_offset if j == self._num_joints - 1 else 0.0)
            pos = pos + length * rot[..., :, 2]
        return pos, origins, axes

    def replace(self, **changes: object) -> "QuasiStaticSpineHand":
        """A copy of this hand with some config fields changed (e.g. for randomisation)."""
        return QuasiStaticSpineHand(dataclasses.replace(self.config, **changes))
