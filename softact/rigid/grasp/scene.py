"""Initial grasp placement: object pose and the teleoperated fingertip targets for each object."""

from __future__ import annotations

import numpy as np

from softact.rigid.grasp.hand import ThreeDigitHand
from softact.rigid.grasp.objects import GraspObject

CONTACT_HEIGHT = 0.055
"""Height of the fingertip contacts above the palm, m."""
CLEARANCE = 0.005
"""Gap between the object's lower end and the palm, m."""


def object_start(obj: GraspObject) -> np.ndarray:
    """Centre of the upright object at the start of an episode, m.

    The lower end sits ``CLEARANCE`` above the palm, or the centre at the contact height when that
    is higher or the object is ``held_at_centre``.
    """
    if obj.held_at_centre:
        return np.array([0.0, 0.0, CONTACT_HEIGHT])
    return np.array([0.0, 0.0, max(obj.size[2] / 2 + CLEARANCE, CONTACT_HEIGHT)])


def contact_targets(hand: ThreeDigitHand, obj: GraspObject, squeeze: float) -> np.ndarray:
    """Fingertip-centre targets of the nominal grasp: touching the object, pushed ``squeeze`` m in.

    The thumb touches the object's +x side at y = 0; index and middle touch the −x side in their
    own flexion planes (y = ±finger_spacing/2).

    Returns:
        ``(3, 3)`` targets for thumb, index, middle, m.
    """
    rho = hand.config.tip_radius
    ys = hand.bases[:, 1]
    out = np.empty((3, 3))
    for j in range(3):
        side = 1.0 if j == 0 else -1.0
        y = ys[j]
        if obj.kind == "cylinder":
            reach = obj.size[0] + rho - squeeze  # tip centre distance from the can axis
            x = side * np.sqrt(max(reach * reach - y * y, 0.0))
        else:
            x = side * (obj.size[0] / 2 + rho - squeeze)
        out[j] = np.array([x, y, CONTACT_HEIGHT])
    return out


def nominal_pose(hand: ThreeDigitHand, obj: GraspObject, squeeze: float) -> tuple[np.ndarray, np.ndarray]:
    """Joint targets of the demonstrated grasp and the joint angles at first touch.

    Returns:
        ``(theta_squeeze, theta_touch)``, each ``(7,)`` rad.
    """
    return hand.grasp_ik(contact_targets(hand, obj, squeeze)), hand.grasp_ik(contact_targets(hand, obj, 0.0))
