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

from dataclasses import dataclass

import numpy as np

from softact.config import require
from softact.hands.spine_kernels import batch_tips, batch_tips_jacobians


MAX_HAND_LENGTH = 0.5
"""Upper bound on the spine hand's lengths (``base_radius``, ``capsule_length``, ``tip_offset``), m:
more than half a metre is larger than any hand, so such a value was almost surely given in mm."""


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
        for name in ("base_radius", "capsule_length", "tip_offset"):
            value = getattr(self, name)
            require(value <= MAX_HAND_LENGTH, name,
                    f"must be <= {MAX_HAND_LENGTH} m (a hand-scale length in metres; mm given?), got {value}")


@dataclass(frozen=True, eq=False)
class SpineKinematics:
    """The spine hand's geometry in the form the compiled kernels take."""

    frames: np.ndarray
    """``(N_f, 3, 3)`` base orientation per finger, columns = finger x, y, z."""
    joint1: np.ndarray
    """``(N_f, 3)`` first actuated joint per finger (distal end of the fixed capsule), m."""
    lengths: np.ndarray
    """``(J,)`` joint-to-joint lengths, the last one to the fingertip, m."""
    stiffness: float
    """Joint stiffness about each bending axis, N·m/rad."""


class QuasiStaticSpineHand:
    """:class:`~softact.hands.SoftHandModel` with joint angle = torque / stiffness.

    Args:
        config: Hand geometry and stiffness; defaults to :class:`SpineHandConfig()`.
    """

    supports_batched_jacobian = True
    """``fingertip_positions_and_jacobian`` accepts ``(..., N_f, A)`` batches."""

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
        # Length from each joint to the next (the last one reaches the fingertip).
        lengths = np.full(self._num_joints, c.capsule_length)
        lengths[-1] += c.tip_offset
        self.kinematics = SpineKinematics(
            frames=np.ascontiguousarray(frames), joint1=np.ascontiguousarray(self._joint1), lengths=lengths,
            stiffness=float(c.joint_stiffness),
        )
        """Arrays the compiled kernels take (also used by the fused Stage 2 tracker)."""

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
        tau = self._check(actuation)
        k = self.kinematics
        tips = batch_tips(tau.reshape(-1, *tau.shape[-2:]), k.frames, k.joint1, k.lengths, k.stiffness)
        return tips.reshape(*tau.shape[:-1], 3)

    def fingertip_jacobian(self, actuation: np.ndarray) -> np.ndarray:
        """Analytic ``∂tip/∂τ``, ``(..., N_f, A)`` → ``(..., N_f, 3, A)``, m/(N·m)."""
        return self.fingertip_positions_and_jacobian(actuation)[1]

    def fingertip_positions_and_jacobian(self, actuation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Fingertips ``(..., N_f, 3)`` and Jacobian ``(..., N_f, 3, A)`` from one forward pass.

        Column ``2j + a`` of a finger's Jacobian is ``(axis_a × (tip − origin_j)) / k`` with joint
        ``j``'s world bending axis ``a`` (x, then the rotated y).
        """
        tau = self._check(actuation)
        k = self.kinematics
        tips, jacs = batch_tips_jacobians(tau.reshape(-1, *tau.shape[-2:]), k.frames, k.joint1, k.lengths, k.stiffness)
        return tips.reshape(*tau.shape[:-1], 3), jacs.reshape(*tau.shape[:-1], 3, self.actuation_dim)

    def sample_workspace(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Fingertips for ``n`` uniform random actuations, ``(N_f, n, 3)``, m."""
        lo, hi = self.actuation_limits()
        tau = rng.uniform(lo, hi, size=(n, *lo.shape))
        return np.swapaxes(self.fingertip_positions(tau), 0, 1)

    # -- internals -----------------------------------------------------------------------
    def _check(self, actuation: np.ndarray) -> np.ndarray:
        a = np.ascontiguousarray(actuation, dtype=float)
        if a.ndim < 2 or a.shape[-2:] != (self.num_fingers, self.actuation_dim):
            raise ValueError(
                f"actuation: expected shape (..., {self.num_fingers}, {self.actuation_dim}) (N·m), got {a.shape}"
            )
        return a
