"""Kinematics of the three-digit rigid hand (thumb, index, middle; θ ∈ R⁷).

Palm frame (metres): z is normal to the palm (the object is held above it), x points from the
index/middle side to the thumb side, y across the palm. ``θ = [ψ, t1, t2, i1, i2, m1, m2]`` (rad):
thumb opposition ψ, then proximal and distal flexion of thumb, index and middle. Every digit is a
planar two-link chain whose flexion plane contains the palm normal; index and middle flex toward
+x, the thumb toward −x within a plane turned by ψ about the palm normal (ψ > 0 swings the thumb
tip toward +y). The fingertip is a sphere of radius ``tip_radius`` centred at the chain's end.

Fingertip frame: z along the distal phalanx, x the palmar direction (the flexion side, where the
taxels are), y = z × x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softact.config import require
from softact.errors import InputError

DIGITS = ("thumb", "index", "middle")
JOINT_NAMES = ("thumb_opposition", "thumb_proximal", "thumb_distal", "index_proximal", "index_distal", "middle_proximal", "middle_distal")
DIGIT_OF_JOINT = np.array([0, 0, 0, 1, 1, 2, 2])
"""Digit index of each joint (the thumb owns the opposition motor)."""
FLEX_JOINTS = ((1, 2), (3, 4), (5, 6))
"""Indices of (proximal, distal) flexion joints of each digit."""


def force_motor_map(include_opposition: bool = False) -> np.ndarray:
    """``M`` of Eq. 9 for this hand: each fingertip sensor drives its own digit's flexion motors.

    The paper's M also maps the thumb sensor to the opposition motor. On the iCub, opposition
    swings the thumb toward the fingers, which adds squeeze. On this hand ψ moves the thumb tip
    tangentially to the grasp, so a force command on it only pushes the object sideways (it yawed
    the objects and unloaded the middle finger). It is therefore left out unless
    ``include_opposition``.

    Returns:
        ``(7, 3)`` 0/1 matrix.
    """
    m = (DIGIT_OF_JOINT[:, None] == np.arange(3)[None, :]).astype(float)
    if not include_opposition:
        m[0, :] = 0.0
    return m


@dataclass(kw_only=True, frozen=True)
class HandConfig:
    """Geometry and joint limits of the three-digit hand."""

    half_span: float = 0.055
    """Distance of the thumb base (+x) and of the finger bases (−x) from the palm centre, m."""
    finger_spacing: float = 0.024
    """y distance between index (+y) and middle (−y) bases, m."""
    link_lengths: tuple[float, float] = (0.045, 0.035)
    """Proximal and distal phalanx lengths (base to fingertip centre), m."""
    tip_radius: float = 0.008
    """Fingertip sphere radius, m."""
    flex_limits: tuple[float, float, float, float] = (-0.3, 1.6, 0.0, 1.8)
    """(proximal lo, proximal hi, distal lo, distal hi) flexion limits, rad."""
    opposition_limits: tuple[float, float] = (-0.9, 0.9)
    """Thumb opposition limits, rad."""

    def __post_init__(self) -> None:
        require(self.half_span > 0, "half_span", f"must be > 0 m, got {self.half_span}")
        require(self.finger_spacing >= 0, "finger_spacing", f"must be >= 0 m, got {self.finger_spacing}")
        require(all(v > 0 for v in self.link_lengths), "link_lengths", f"must be > 0 m, got {self.link_lengths}")
        require(self.tip_radius > 0, "tip_radius", f"must be > 0 m, got {self.tip_radius}")
        lo1, hi1, lo2, hi2 = self.flex_limits
        require(lo1 < hi1 and lo2 < hi2, "flex_limits", f"need lo < hi for both joints, got {self.flex_limits}")
        require(self.opposition_limits[0] < self.opposition_limits[1], "opposition_limits", "need lo < hi")


class ThreeDigitHand:
    """Forward kinematics, Jacobians and grasp inverse kinematics of the hand.

    Args:
        config: Hand geometry; defaults to :class:`HandConfig()`.
    """

    n_theta = 7
    n_digits = 3

    def __init__(self, config: HandConfig | None = None) -> None:
        self.config = config or HandConfig()
        c = self.config
        self.bases = np.array([[c.half_span, 0.0, 0.0], [-c.half_span, c.finger_spacing / 2, 0.0], [-c.half_span, -c.finger_spacing / 2, 0.0]])
        lo1, hi1, lo2, hi2 = c.flex_limits
        self.lower = np.array([c.opposition_limits[0], lo1, lo2, lo1, lo2, lo1, lo2])
        self.upper = np.array([c.opposition_limits[1], hi1, hi2, hi1, hi2, hi1, hi2])

    def _plane_dirs(self, psi: float) -> np.ndarray:
        return np.array([[-np.cos(psi), np.sin(psi), 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])

    def fingertips(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fingertip centres, frames and position Jacobians.

        Args:
            theta: ``(7,)`` joint angles, rad.

        Returns:
            ``(pos (3, 3), frames (3, 3, 3), jac (3, 3, 7))``: centre of each fingertip sphere
            (m), rotation matrices whose columns are the fingertip x, y, z axes, and
            ``∂pos_j/∂θ`` (m/rad).
        """
        th = np.asarray(theta, dtype=float)
        if th.shape != (7,):
            raise InputError(f"ThreeDigitHand: theta must be (7,) rad, got {th.shape}")
        l1, l2 = self.config.link_lengths
        psi = th[0]
        d = self._plane_dirs(psi)  # (3, 3) flexion direction of each digit
        q1 = th[[1, 3, 5]]
        q12 = q1 + th[[2, 4, 6]]
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
        h = l1 * s1 + l2 * s12
        v = l1 * c1 + l2 * c12
        pos = self.bases + h[:, None] * d
        pos[:, 2] += v
        zhat = np.array([0.0, 0.0, 1.0])
        axial = s12[:, None] * d + c12[:, None] * zhat
        palmar = c12[:, None] * d - s12[:, None] * zhat
        side = np.stack([axial[:, 1] * palmar[:, 2] - axial[:, 2] * palmar[:, 1], axial[:, 2] * palmar[:, 0] - axial[:, 0] * palmar[:, 2], axial[:, 0] * palmar[:, 1] - axial[:, 1] * palmar[:, 0]], axis=-1)
        frames = np.stack([palmar, side, axial], axis=2)
        jac = np.zeros((3, 3, 7))
        j1 = (l1 * c1 + l2 * c12)[:, None] * d - (l1 * s1 + l2 * s12)[:, None] * zhat
        j2 = (l2 * c12)[:, None] * d - (l2 * s12)[:, None] * zhat
        rows = np.arange(3)
        jac[rows, :, [1, 3, 5]] = j1
        jac[rows, :, [2, 4, 6]] = j2
        jac[0, :, 0] = h[0] * np.array([np.sin(psi), np.cos(psi), 0.0])
        return pos, frames, jac

    def digit_ik(self, digit: int, target: np.ndarray) -> np.ndarray:
        """Joint angles putting fingertip ``digit``'s centre at ``target`` (closed form).

        For the thumb ψ turns the flexion plane through the target; index and middle flex in
        their fixed plane (the target's y is ignored for them). The flexed-elbow solution
        (distal angle >= 0) is returned.

        Args:
            digit: 0 thumb, 1 index, 2 middle.
            target: ``(3,)`` fingertip centre, m.

        Returns:
            ``(3,)`` ``[ψ, q1, q2]`` for the thumb, ``(2,)`` ``[q1, q2]`` otherwise.

        Raises:
            InputError: Target out of reach.
        """
        l1, l2 = self.config.link_lengths
        rel = np.asarray(target, dtype=float) - self.bases[digit]
        if digit == 0:
            h = float(np.hypot(rel[0], rel[1]))
            psi = float(np.arctan2(rel[1], -rel[0]))
        else:
            h, psi = float(rel[0]), 0.0
        v = float(rel[2])
        r2 = h * h + v * v
        c2 = (r2 - l1 * l1 - l2 * l2) / (2 * l1 * l2)
        if not -1.0 <= c2 <= 1.0:
            raise InputError(f"ThreeDigitHand.digit_ik: target {target} out of reach of {DIGITS[digit]}")
        q2 = float(np.arccos(c2))
        # Angle from the palm normal (z) toward the flexion direction (h).
        q1 = float(np.arctan2(h, v) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2)))
        return np.array([psi, q1, q2]) if digit == 0 else np.array([q1, q2])

    def grasp_ik(self, targets: np.ndarray) -> np.ndarray:
        """Full ``θ`` (7,) from three fingertip-centre targets ``(3, 3)`` (thumb, index, middle)."""
        t = self.digit_ik(0, targets[0])
        i = self.digit_ik(1, targets[1])
        m = self.digit_ik(2, targets[2])
        return np.concatenate([t, i, m])
