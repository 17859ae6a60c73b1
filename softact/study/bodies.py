"""Finger-body contacts of the spine hand: capsule segments of each finger against the task's object.

The pad model (:mod:`softact.study.contact`) lets only the fingertip pads touch. A power grasp also
presses the inside of the fingers on the object. Here each finger's spine is a chain of capsules of
radius ``body_radius`` (the FEM finger's radius) around the segments ``P_k → P_{k+1}`` between its
joints (``P_1`` = first actuated joint, ``P_{k+1}`` = distal end of capsule ``k``). Capsules
``1 … num_capsules − 2`` are tested (the fixed base capsule belongs to the palm; the last one ends
in the pad, which the pad model handles). Per frame, finger and capsule (world frame, SI units):

1. **Closest point.** The point ``x(s) = P_k + s (P_{k+1} − P_k)``, ``s ∈ [0, 1]``, of least object
   signed distance (``body_samples`` samples, then ternary-search refinement; exact for convex
   objects, whose distance along a segment is convex). The capsule touches when
   ``sdf(x) < body_radius``: penetration ``d = body_radius − sdf(x)``, normal ``n = ∇sdf(x)``,
   contact point ``x − sdf(x) n``.
2. **Normal force.** The blocked finger's linear answer at ``x``: ``N = d / (nᵀ C_x n + 1/k_pad)``
   with ``C_x = J_x K⁻¹ J_xᵀ k²`` the Cartesian compliance at ``x`` (``J_x = (1 − s) ∂P_k/∂τ +
   s ∂P_{k+1}/∂τ``, exact on a rigid capsule) in series with the pad stiffness (the soft body).
   The commanded pose is used (no blocking of the body itself), so this is the force a small
   penetration asks for; it is capped at ``d k_pad``.
3. **Pass-through.** A capsule whose axis point is inside the object (``sdf(x) < 0``, deeper than its
   radius) is in a pose the real finger cannot reach — it would have been stopped at the surface,
   and the object normal there may point to the far side. Such capsules are not contacts; they are
   flagged in ``through`` (the object pose follows the demonstration, not the hand, so the EE path
   can drive finger bodies through it).

These contacts join the pads' in the hold test (:func:`softact.study.hold.evaluate_grasp`,
``ContactConfig.finger_bodies``); they do not move the contact-resolved fingertips.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from softact.errors import InputError
from softact.hands.spine import QuasiStaticSpineHand
from softact.synth.objects import RigidObject


@dataclass(kw_only=True, eq=False)
class BodyContacts:
    """Finger-body contacts per frame, finger and capsule (world frame). Shapes ``(T, N_f, K, ...)``."""

    point: np.ndarray
    """``(T, N_f, K, 3)`` contact point on the object surface, m (the capsule's closest point where free)."""
    normal: np.ndarray
    """``(T, N_f, K, 3)`` outward object normal."""
    depth: np.ndarray
    """``(T, N_f, K)`` penetration of the capsule, m (0 without contact)."""
    force: np.ndarray
    """``(T, N_f, K)`` normal force bound N, N (0 without contact)."""
    through: np.ndarray | None = None
    """``(T, N_f, K)`` bool: the capsule's axis passed into the object (not counted as a contact)."""

    @property
    def active(self) -> np.ndarray:
        """``(T, N_f, K)`` bool: the capsule touches the object."""
        return self.depth > 0


def joint_points(hand: QuasiStaticSpineHand, actuation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Joint points ``P_1 … P_{num_capsules}`` of every finger and their torque Jacobians (EE frame).

    Args:
        hand: The spine hand.
        actuation: ``(T, N_f, A)`` torques, N·m.

    Returns:
        ``(points (T, N_f, M, 3) m, jacobians (T, N_f, M, 3, A) m/(N·m))`` with ``M = num_capsules``:
        ``P_1`` is the first actuated joint (fixed), ``P_m`` the distal end of capsule ``m − 1``.
    """
    cfg = hand.config
    act = np.asarray(actuation, dtype=np.float64)
    t_n, nf, a_n = act.shape
    m_n = cfg.num_capsules
    pts = np.zeros((t_n, nf, m_n, 3))
    jac = np.zeros((t_n, nf, m_n, 3, a_n))
    joint1 = hand.base_positions + cfg.capsule_length * hand.finger_frames[:, :, 2]
    pts[:, :, 0] = joint1[None]
    for m in range(2, m_n + 1):
        sub = QuasiStaticSpineHand(dataclasses.replace(cfg, num_capsules=m, tip_offset=0.0))
        c, j = sub.fingertip_positions_and_jacobian(act[..., : 2 * (m - 1)])
        pts[:, :, m - 1] = c
        jac[:, :, m - 1, :, : 2 * (m - 1)] = j
    return pts, jac


def closest_on_segments(obj: RigidObject, start: np.ndarray, stop: np.ndarray, *, samples: int = 9,
                        refinements: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Parameter ``s ∈ [0, 1]`` of least signed distance on each segment ``start → stop`` (object frame, ``(N, 3)``).

    Returns:
        ``(s (N,), sdf at x(s) (N,))``.
    """
    grid = np.linspace(0.0, 1.0, samples)
    pts = start[:, None] + grid[None, :, None] * (stop - start)[:, None]
    d = obj.sdf(pts.reshape(-1, 3)).reshape(len(start), samples)
    k = np.argmin(d, axis=1)
    lo = grid[np.maximum(k - 1, 0)]
    hi = grid[np.minimum(k + 1, samples - 1)]
    for _ in range(refinements):
        m1, m2 = lo + (hi - lo) / 3, hi - (hi - lo) / 3
        d1 = obj.sdf(start + m1[:, None] * (stop - start))
        d2 = obj.sdf(start + m2[:, None] * (stop - start))
        lo, hi = np.where(d1 > d2, m1, lo), np.where(d1 > d2, hi, m2)
    s = 0.5 * (lo + hi)
    best = obj.sdf(start + s[:, None] * (stop - start))
    # Keep the best sample where the refinement lost to it (a non-convex object).
    sample_best = d[np.arange(len(start)), k]
    s = np.where(sample_best < best, grid[k], s)
    return s, np.minimum(best, sample_best)


def body_contacts(hand: QuasiStaticSpineHand, actuation: np.ndarray, ee_pose: np.ndarray, obj: RigidObject,
                  object_pose: np.ndarray, *, body_radius: float, pad_stiffness: float, samples: int = 9) -> BodyContacts:
    """Evaluate the finger-body contacts (module docstring) along a trajectory.

    Args:
        hand: The spine hand (its actuation already clipped to the limits).
        actuation: ``(T, N_f, A)`` torques, N·m.
        ee_pose: ``(T, 7)`` EE pose in the world.
        obj: The task's object.
        object_pose: ``(T, 7)`` object pose in the world.
        body_radius: Capsule radius, m.
        pad_stiffness: Soft-body stiffness in series with the finger, N/m.
        samples: Samples per capsule before refinement.

    Raises:
        InputError: Mismatched frame counts or a hand with fewer than 3 capsules.
    """
    from softact.geometry import quat_to_matrix

    act = np.asarray(actuation, dtype=np.float64)
    t_n, nf, _ = act.shape
    if ee_pose.shape != (t_n, 7) or object_pose.shape != (t_n, 7):
        raise InputError(f"body contacts: actuation {act.shape}, ee_pose {ee_pose.shape}, object_pose {object_pose.shape} disagree")
    if hand.config.num_capsules < 3:
        raise InputError(f"body contacts: the hand needs >= 3 capsules (has {hand.config.num_capsules})")
    pts, jac = joint_points(hand, act)
    kk = hand.config.num_capsules - 2  # capsules 1 … num_capsules − 2
    r_ee = quat_to_matrix(ee_pose[:, 3:])
    r_obj = quat_to_matrix(object_pose[:, 3:])
    world = np.einsum("tij,tfmj->tfmi", r_ee, pts) + ee_pose[:, None, None, :3]
    local = np.einsum("tji,tfmj->tfmi", r_obj, world - object_pose[:, None, None, :3])
    a = local[:, :, :kk].reshape(-1, 3)
    b = local[:, :, 1 : kk + 1].reshape(-1, 3)
    s, dist = closest_on_segments(obj, a, b, samples=samples)
    x = a + s[:, None] * (b - a)
    n_loc = obj.normal(x)
    through = (dist < 0).reshape(t_n, nf, kk)
    depth = np.where(through, 0.0, np.maximum(body_radius - dist, 0.0).reshape(t_n, nf, kk))
    s = s.reshape(t_n, nf, kk)
    n_loc = n_loc.reshape(t_n, nf, kk, 3)
    point_loc = (x - dist[:, None] * n_loc.reshape(-1, 3)).reshape(t_n, nf, kk, 3)
    normal = np.einsum("tij,tfkj->tfki", r_obj, n_loc)
    point = np.einsum("tij,tfkj->tfki", r_obj, point_loc) + object_pose[:, None, None, :3]
    # Compliance at x along n (EE frame): J_x = (1 − s) J_k + s J_{k+1}; C = J_θ K⁻¹ J_θᵀ = k J Jᵀ.
    j_x = (1 - s)[..., None, None] * jac[:, :, :kk] + s[..., None, None] * jac[:, :, 1 : kk + 1]
    n_ee = np.einsum("tji,tfkj->tfki", r_ee, normal)
    jn = np.einsum("tfki,tfkia->tfka", n_ee, j_x)
    cn = hand.config.joint_stiffness * np.sum(jn**2, axis=-1) + 1.0 / pad_stiffness
    force = np.minimum(depth / cn, depth * pad_stiffness)
    return BodyContacts(point=point, normal=normal, depth=depth, force=np.where(depth > 0, force, 0.0), through=through)
