"""Synthetic retargeted episodes from the quasi-static spine hand (tests, benchmarks, smoke runs).

An episode is a reach–grasp–hold–release motion: every finger's actuation follows a smooth
(minimum-jerk) ramp from rest to a random flexion goal, holds it, and relaxes again, plus a
low-amplitude smooth wobble; the fingertips are the hand model's (so ``fingertip_actual`` is exact
for the quasi-static model), the reference and target equal the reached fingertips plus a small
offset, and the EE follows a smooth approach. These are **not** retargeted human demos.
"""

from __future__ import annotations

import json

import numpy as np

from softact.config import config_to_dict
from softact.hands.spine import QuasiStaticSpineHand
from softact.policy.data import RETARGET_FORMAT, Episode


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def grasp_profile(num_frames: int, hold: tuple[float, float] = (0.35, 0.75)) -> np.ndarray:
    """Grasp activation in [0, 1] per frame: ramp up, hold over ``hold`` (fractions of T), ramp down."""
    s = np.linspace(0.0, 1.0, num_frames)
    a, b = hold
    return _min_jerk(s / a) * (1.0 - _min_jerk((s - b) / (1.0 - b)))


def synthetic_episode(
    hand: QuasiStaticSpineHand, rng: np.random.Generator, *, num_frames: int = 60, fps: float = 30.0,
    task: str = "synthetic_grasp", goal_fraction: float = 0.6, wobble: float = 0.05, with_object: bool = True,
    name: str = "synthetic",
) -> Episode:
    """One synthetic episode for ``hand``.

    Args:
        hand: The spine hand (its limits bound the actuation).
        rng: Random source (goals, wobble phases, EE path).
        num_frames: Frames ``T``.
        fps: Frame rate, 1/s.
        task: Task label.
        goal_fraction: Largest flexion goal as a fraction of the torque limit.
        wobble: Amplitude of the smooth wobble as a fraction of the torque limit.
        with_object: Include an ``object_pose`` (a point in front of the palm, fixed in the world).
        name: Episode label.
    """
    lo, hi = hand.actuation_limits()
    nf, a = lo.shape
    t = np.arange(num_frames) / fps
    profile = grasp_profile(num_frames)
    goal = np.zeros((nf, a))
    goal[:, 0::2] = rng.uniform(0.3, 1.0, size=(nf, a // 2)) * goal_fraction * hi[:, 0::2]  # inward flexion
    goal[:, 1::2] = rng.uniform(-0.2, 0.2, size=(nf, a // 2)) * goal_fraction * hi[:, 1::2]
    freq = rng.uniform(0.3, 1.0, size=(nf, a))
    phase = rng.uniform(0, 2 * np.pi, size=(nf, a))
    wob = wobble * hi[None] * np.sin(2 * np.pi * freq[None] * t[:, None, None] + phase[None])
    act = np.clip(profile[:, None, None] * goal[None] + wob * profile[:, None, None], lo, hi)
    tips = hand.fingertip_positions(act)
    offset = rng.normal(0.0, 0.0005, size=(1, nf, 3))
    start = rng.normal([0.0, 0.0, 0.25], 0.02)
    end = start + np.array([0.0, 0.0, -0.08]) + rng.normal(0, 0.01, 3)
    reach = _min_jerk(np.linspace(0, 1, num_frames) / 0.4)[:, None]
    pos = start + reach * (end - start)
    yaw = 0.2 * rng.uniform(-1, 1) * reach[:, 0]
    quat = np.stack([np.cos(yaw / 2), np.zeros_like(yaw), np.zeros_like(yaw), np.sin(yaw / 2)], axis=1)
    ee = np.concatenate([pos, quat], axis=1)
    obj = None
    if with_object:
        obj = np.tile(np.concatenate([end + [0.0, 0.0, 0.06], [1.0, 0.0, 0.0, 0.0]]), (num_frames, 1))
    hand_desc = dict(config_to_dict(hand.config), model=type(hand).__name__, num_fingers=nf, actuation_dim=a)
    return Episode(
        name=name, task=task, fps=fps, actuation=act, fingertip_actual=tips, fingertip_reference=tips + offset,
        fingertip_target=tips + 0.5 * offset, ee_pose=ee, object_pose=obj, hand=hand_desc,
        finger_mapping=np.arange(nf) % 5, finger_loads=np.where(np.arange(5) < nf, 1.0, 0.0),
    )


def episode_arrays(ep: Episode, method: str = "synthetic") -> dict[str, np.ndarray]:
    """The episode as a ``softact-retarget/1`` key → array mapping (the keys a policy reads, plus
    ``method``, ``finger_allocation`` and ``tracking_rmse``)."""
    err = ep.fingertip_target - ep.fingertip_actual
    nf = ep.num_fingers
    mapping = ep.finger_mapping if ep.finger_mapping is not None else np.arange(nf) % 5
    out: dict[str, np.ndarray] = {
        "format": np.array(RETARGET_FORMAT), "fps": np.array(float(ep.fps)), "method": np.array(method),
        "task": np.array(ep.task), "demo": np.array(ep.demo),
        "finger_loads": ep.finger_loads if ep.finger_loads is not None else np.zeros(5),
        "finger_allocation": np.bincount(mapping, minlength=5).astype(np.int64), "finger_mapping": mapping.astype(np.int64),
        "ee_pose": ep.ee_pose, "fingertip_reference": ep.fingertip_reference, "fingertip_target": ep.fingertip_target,
        "fingertip_actual": ep.fingertip_actual, "actuation": ep.actuation,
        "tracking_rmse": np.sqrt(np.mean(np.sum(err**2, axis=-1), axis=0)),
        "hand": np.array(json.dumps(ep.hand or {})), "config": np.array(json.dumps({"method": method})),
    }
    if ep.object_pose is not None:
        out["object_pose"] = ep.object_pose
    return out
