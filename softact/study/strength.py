"""The study hand's bending-torque limit from the finger's own numbers (issue 7).

The global default ``SpineHandConfig.torque_limit = 0.05 N·m`` has no physical basis. The study
derives its limit from what the demonstrations ask of one spine finger:

``τ_max = k Θ / J + F_max L``

- **Posture.** Curling the finger to a contact pose bends it by a total angle ``Θ`` (rad). The
  spine's joints are springs of stiffness ``k`` (0.2 N·m/rad per bending axis); spread over its
  ``J = num_capsules − 1`` actuated joints (equal torques give equal angles, ``θ = τ / k``) that
  costs ``k Θ / J`` on every joint. ``Θ`` is the largest total flexion of a demonstrated human
  finger on a frame where it touches the object: the sum of the angles between consecutive bones
  of its chain (metacarpal → proximal → middle → distal), an angle that does not change with the
  scale that maps the human hand onto the robot's (:func:`contact_curl`).
- **Contact force.** Applying a force ``F`` across the finger at its tip needs ``F L`` at the
  first joint, the one with the longest lever arm; ``L = num_capsules × capsule_length`` (80 mm,
  the finger's length from its base; the first actuated joint is one capsule above the base, so
  this bounds its 70 mm arm to the pad centre from above). ``F_max`` is the largest summed
  demonstrated contact force on one human finger over the frames (:func:`contact_force_max`;
  robot fingers that share a human finger split it, so this bounds theirs from above).

:func:`derive_torque_limit` evaluates it for a set of demos; ``docs/results.md`` gives the numbers
and ``configs/pipeline_*.yaml`` the value (``PipelineConfig.torque_limit``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from softact.demo import Demo
from softact.errors import InputError
from softact.hands.spine import SpineHandConfig
from softact.retarget.finger_forces import contact_fingers


def torque_limit_formula(*, joint_stiffness: float, curl: float, joints: int, contact_force: float,
                         lever_arm: float) -> float:
    """``k Θ / J + F L`` (module docstring), N·m.

    Args:
        joint_stiffness: ``k``, N·m/rad per joint and bending axis.
        curl: ``Θ``, total flexion of the finger, rad.
        joints: ``J``, actuated joints sharing the flexion.
        contact_force: ``F``, force across the fingertip, N.
        lever_arm: ``L``, distance from the first joint to where ``F`` acts, m.

    Raises:
        InputError: Non-positive stiffness, joints or lever arm, or negative curl or force.
    """
    if joint_stiffness <= 0 or joints < 1 or lever_arm <= 0:
        raise InputError(f"torque limit: joint_stiffness ({joint_stiffness} N·m/rad), joints ({joints}) and lever_arm "
                         f"({lever_arm} m) must be positive")
    if curl < 0 or contact_force < 0:
        raise InputError(f"torque limit: curl ({curl} rad) and contact_force ({contact_force} N) must be >= 0")
    return joint_stiffness * curl / joints + contact_force * lever_arm


def _finger_chains(demo: Demo) -> dict[int, list[int]]:
    """Joint chain (root first, fingertip last) of every human finger label 0…4."""
    parents = np.asarray(demo.joint_parents, dtype=np.int64)
    chains: dict[int, list[int]] = {}
    for f, tip in enumerate(np.asarray(demo.fingertip_joints, dtype=np.int64)):
        chain = [int(tip)]
        while parents[chain[-1]] >= 0:
            chain.append(int(parents[chain[-1]]))
        chains[f] = chain[::-1]
    return chains


def contact_curl(demo: Demo) -> float:
    """Largest total flexion ``Θ`` (rad) of a human finger on a frame where that finger touches the object.

    Flexion of a finger = sum of the angles between consecutive bone directions of its joint chain
    (the wrist → knuckle bone first). Frames and fingers with no demo contact are ignored.

    Raises:
        InputError: A demo without contacts on any finger.
    """
    fingers = contact_fingers(demo)
    frames = np.asarray(demo.contact_frame, dtype=np.int64)
    joints = np.asarray(demo.joints, dtype=np.float64)
    best = -1.0
    for f, chain in _finger_chains(demo).items():
        touch = np.unique(frames[fingers == f])
        if touch.size == 0 or len(chain) < 3:
            continue
        bones = np.diff(joints[touch][:, chain], axis=1)  # (T, B, 3)
        bones /= np.maximum(np.linalg.norm(bones, axis=-1, keepdims=True), 1e-12)
        cos = np.clip(np.sum(bones[:, 1:] * bones[:, :-1], axis=-1), -1.0, 1.0)
        best = max(best, float(np.arccos(cos).sum(axis=1).max()))
    if best < 0:
        raise InputError(f"demo of task {demo.task!r}: no contact on any finger, so no contact pose to curl to")
    return best


def contact_force_max(demo: Demo) -> float:
    """Largest magnitude (N) of the summed demonstrated contact force on one human finger in one frame (palm excluded)."""
    fingers = contact_fingers(demo)
    frames = np.asarray(demo.contact_frame, dtype=np.int64)
    force = np.asarray(demo.contact_force, dtype=np.float64)
    best = 0.0
    for f in range(5):
        sel = fingers == f
        if not sel.any():
            continue
        total = np.zeros((int(demo.num_frames), 3))
        np.add.at(total, frames[sel], force[sel])
        best = max(best, float(np.linalg.norm(total, axis=1).max()))
    return best


def derive_torque_limit(demos: Sequence[Demo], hand: SpineHandConfig) -> dict[str, Any]:
    """The study's torque limit for ``demos`` on ``hand`` (module docstring).

    Returns:
        ``torque_limit`` (N·m), its parts ``posture`` (k Θ / J) and ``force`` (F_max L), the inputs
        ``curl`` (rad), ``contact_force`` (N), ``joints``, ``lever_arm`` (m), ``joint_stiffness`` and
        the per-demo ``per_demo`` ``{task: {curl, contact_force}}``.
    """
    if not demos:
        raise InputError("torque limit: no demos given")
    per = {d.task: {"curl": contact_curl(d), "contact_force": contact_force_max(d)} for d in demos}
    curl = max(v["curl"] for v in per.values())
    force = max(v["contact_force"] for v in per.values())
    joints = hand.num_capsules - 1
    lever = hand.num_capsules * hand.capsule_length
    k = hand.joint_stiffness
    return {"torque_limit": torque_limit_formula(joint_stiffness=k, curl=curl, joints=joints, contact_force=force, lever_arm=lever),
            "posture": k * curl / joints, "force": force * lever, "curl": curl, "contact_force": force,
            "joints": joints, "lever_arm": lever, "joint_stiffness": k, "per_demo": per}
