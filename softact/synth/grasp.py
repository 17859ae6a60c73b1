"""Grasp synthesis: close fingers until they touch an object's analytic surface.

Closing follows the classic "close until contact" rule of grasp planners: all flexion joints of a
finger move together along a straight path in joint space from the open to the closed angles;
when a phalanx touches, its joint and the joints proximal to it stop and the distal ones keep
closing. Each stop is bracketed by sampling the path and then found by bisection on the common path parameter against the object's signed
distance (a few µm of tolerance), with a small target penetration so that contacts form patches.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np

from softact.synth.hand import HandTemplate
from softact.synth.objects import RigidObject
from softact.synth.posing import pose_hand
from softact.synth.skeleton import BASE_JOINTS

log = logging.getLogger(__name__)


class FingerPenetrationError(ValueError):
    """A finger already penetrates the object (or an obstacle) in its open pose, so it cannot close onto it."""


def finger_vertices(template: HandTemplate, finger: int) -> np.ndarray:
    """Vertices skinned mostly to the segments of ``finger`` (0 thumb .. 4 little)."""
    base = BASE_JOINTS[finger]
    return np.flatnonzero(np.isin(template.vertex_segment, [base, base + 1, base + 2]))


def segment_radii(template: HandTemplate) -> np.ndarray:
    """Approximate radius (m) of the bone segment starting at each joint ``(21,)`` (0 where none).

    The median distance from the bone axis of the vertices skinned (weight > 0.9) to that segment.
    """
    radii = np.zeros(len(template.joints))
    for f, base in enumerate(BASE_JOINTS):
        for j in range(base, base + 3):
            own = np.flatnonzero((template.vertex_segment == j) & (template.skin_weights[:, j] > 0.9))
            if own.size:
                radii[j] = float(np.median(_segment_distance(template.vertices[own], template.joints[j], template.joints[j + 1])))
    return radii


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    t = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-18), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[:, None] * ab), axis=1)


def finger_obstacle(
    template: HandTemplate, joints: np.ndarray, fingers: tuple[int, ...], radii: np.ndarray | None = None
) -> Callable[[np.ndarray], np.ndarray]:
    """Signed distance (m) to the capsules of ``fingers`` posed at ``joints (21, 3)``.

    Used to stop the thumb on the fingers it wraps over (a capsule model of the other fingers).
    """
    r = segment_radii(template) if radii is None else radii
    caps = [(joints[j].copy(), joints[j + 1].copy(), r[j]) for f in fingers for j in range(BASE_JOINTS[f], BASE_JOINTS[f] + 3)]

    def sdf(points: np.ndarray) -> np.ndarray:
        return np.min(np.stack([_segment_distance(points, a, b) - rad for a, b, rad in caps], axis=1), axis=1)

    return sdf


def close_finger(
    template: HandTemplate,
    obj: RigidObject,
    finger: int,
    angles_open: np.ndarray,
    angles_closed: np.ndarray,
    hand_rotation: np.ndarray,
    hand_position: np.ndarray,
    *,
    penetration: float = 0.0015,
    tolerance: float = 1e-5,
    sequential: bool = False,
    sweep_steps: int = 24,
    obstacle: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[np.ndarray, list[int]]:
    """Close one finger onto ``obj`` and return its contact angles.

    Args:
        template: The hand.
        obj: The object (its frame is the reference frame here).
        finger: Finger to close, 0 thumb .. 4 little.
        angles_open: ``(5, 4)`` full-hand open pose, rad (other fingers stay as given).
        angles_closed: ``(5, 4)`` fully closed pose, rad (only row ``finger`` is used).
        hand_rotation: ``(3, 3)`` hand-to-object rotation.
        hand_position: ``(3,)`` wrist position in the object frame, m.
        penetration: Depth at which a phalanx counts as touching, m.
        tolerance: Bisection tolerance on the path parameter.
        sequential: Close one joint at a time, proximal first (each until any link distal to it
            touches) instead of all joints together; gives wrapping power grasps.
        sweep_steps: Samples of the whole path used to bracket the first touch before bisection
            (a finger can sweep past a small object between the open and closed poses).
        obstacle: Optional signed distance (object frame, m) of other hand parts; the finger also
            stops where it touches them (no penetration target).

    Returns:
        ``angles (5, 4)`` with row ``finger`` at the contact pose, and the list of joints whose
        segment touched the object (empty if the finger closed fully without touching).

    Raises:
        FingerPenetrationError: If the finger already penetrates the object in the open pose.
    """
    verts = finger_vertices(template, finger)
    seg = template.vertex_segment[verts]
    base = int(BASE_JOINTS[finger])
    open_row = np.asarray(angles_open, float)[finger]
    closed_row = np.asarray(angles_closed, float)[finger]
    current = np.asarray(angles_open, dtype=np.float64).copy()
    active = [1, 2, 3]
    touched: list[int] = []
    s0 = 0.0

    def pose_at(s: float) -> np.ndarray:
        a = current.copy()
        for d in active:
            a[finger, d] = open_row[d] + s * (closed_row[d] - open_row[d])
        if 1 in active:
            a[finger, 0] = open_row[0] + s * (closed_row[0] - open_row[0])
        return a

    def clearance(s: float) -> tuple[float, int]:
        first = base + active[0] - 1
        moving = seg >= first
        _, v = pose_hand(template, pose_at(s), hand_rotation, hand_position, vertex_subset=verts[moving])
        d = obj.sdf(v) + penetration
        if obstacle is not None:
            d = np.minimum(d, obstacle(v))
        i = int(np.argmin(d))
        return float(d[i]), int(seg[moving][i])

    def first_contact(start: float) -> tuple[float, float] | None:
        """Bracket [lo, hi] of the first touch along the path from ``start`` (sampled sweep)."""
        grid = np.linspace(start, 1.0, max(2, int(np.ceil((1.0 - start) * sweep_steps)) + 1))
        for lo, hi in zip(grid[:-1], grid[1:]):
            if clearance(float(hi))[0] <= 0:
                return float(lo), float(hi)
        return None

    def refine(lo: float, hi: float) -> float:
        """Bisect a first-touch bracket down to ``tolerance``; returns the touching end."""
        while hi - lo > tolerance:
            mid = 0.5 * (lo + hi)
            if clearance(mid)[0] > 0:
                lo = mid
            else:
                hi = mid
        return hi

    g0, _ = clearance(0.0)
    if g0 <= 0:
        raise FingerPenetrationError(f"finger {finger} penetrates the object or an obstacle in the open pose (clearance {g0:.4f} m)")
    if sequential:
        for dof in (1, 2, 3):
            active = [dof]
            g_start, _ = clearance(0.0)
            if g_start <= 0:
                continue
            bracket = first_contact(0.0)
            if bracket is None:
                current = pose_at(1.0)
                continue
            hi = refine(*bracket)
            touched.append(clearance(hi)[1])
            current = pose_at(hi)
        return current, touched
    while active:
        bracket = first_contact(s0)
        if bracket is None:
            current = pose_at(1.0)
            break
        hi = refine(*bracket)
        _, hit = clearance(hi)
        current = pose_at(hi)
        touched.append(hit)
        stop_dof = hit - base + 1  # flexion DOF index of the touching segment
        active = [d for d in active if d > stop_dof]
        s0 = hi
        # The remaining distal joints close on from s0; if their segments already touch there, the
        # finger is done.
        if active and clearance(s0)[0] <= 0:
            break
    return current, touched
