"""Data augmentation: re-retarget each source demo under randomised hand and EE perturbations.

For every episode whose source demo is readable, ``copies`` new episodes are made. Each copy draws
(uniformly, independently, from ``AugmentConfig``):

- the **hand**: capsule length × (1 ± ``capsule_length_scale``), joint stiffness ×
  (1 ± ``stiffness_scale``), finger-base radius × (1 ± ``base_radius_scale``) — a different soft
  hand of the same layout (same ``N_f``, ``A``), so the actuation that reaches a target changes;
- the **EE mounting**: a constant rigid offset of the wrist frame relative to the human hand
  (translation in ``[−ee_translation, ee_translation]³`` m in the wrist frame, rotation of up to
  ``ee_rotation`` rad about a random axis). Only ``wrist_pose`` moves, the hand surface, skeleton
  and contacts stay, so the fingertip targets in the EE frame change;
- the **playback speed**: the demo is resampled in time by a factor in ``1 ± time_scale``
  (positions linearly, quaternions by normalised linear interpolation, contacts moved to the
  nearest new frame).

Then the demo is retargeted again with :func:`softact.retarget.retarget` and the episode's own
retarget config (its ``hand`` field replaced by the perturbed hand).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence

import numpy as np

from softact.demo import Demo
from softact.errors import InputError
from softact.hands.spine import SpineHandConfig
from softact.policy.config import AugmentConfig
from softact.policy.data import Episode, episode_from_result, resolve_demo

log = logging.getLogger(__name__)


def _axis_angle_matrix(axis: np.ndarray, angle: float) -> np.ndarray:
    k = axis / np.linalg.norm(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def offset_wrist(wrist_pose: np.ndarray, translation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """Compose every wrist pose ``(T, 7)`` with a constant local offset (``p + R t``, ``R · ΔR``)."""
    from softact.geometry import matrix_to_quat, quat_to_matrix

    r = quat_to_matrix(wrist_pose[:, 3:])
    pos = wrist_pose[:, :3] + r @ translation
    return np.concatenate([pos, matrix_to_quat(r @ rotation)], axis=1)


def resample_frames(x: np.ndarray, new_frames: int, quaternion: bool = False) -> np.ndarray:
    """Resample a per-frame array ``(T, ...)`` to ``new_frames`` frames over the same span."""
    t_old = x.shape[0]
    s = np.linspace(0.0, t_old - 1.0, new_frames)
    i0 = np.clip(np.floor(s).astype(int), 0, t_old - 1)
    i1 = np.minimum(i0 + 1, t_old - 1)
    w = (s - i0).reshape(-1, *([1] * (x.ndim - 1)))
    if not quaternion:
        return (1 - w) * x[i0] + w * x[i1]
    q0, q1 = x[i0], x[i1]
    q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    q = (1 - w) * q0 + w * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def perturb_demo(demo: Demo, rng: np.random.Generator, cfg: AugmentConfig) -> Demo:
    """A copy of ``demo`` with a wrist-mount offset and a playback-speed change."""
    rot = _axis_angle_matrix(rng.normal(size=3), float(rng.uniform(-cfg.ee_rotation, cfg.ee_rotation)))
    trans = rng.uniform(-cfg.ee_translation, cfg.ee_translation, size=3)
    t_old = demo.num_frames
    speed = float(rng.uniform(1 - cfg.time_scale, 1 + cfg.time_scale))
    t_new = max(2, int(round(t_old / speed))) if t_old > 1 else 1
    wrist = offset_wrist(demo.wrist_pose, trans, rot)

    def pose(p: np.ndarray) -> np.ndarray:
        return np.concatenate([resample_frames(p[:, :3], t_new), resample_frames(p[:, 3:], t_new, quaternion=True)], axis=1)

    frame = np.round(demo.contact_frame * (t_new - 1) / max(t_old - 1, 1)).astype(np.int64)
    return dataclasses.replace(
        demo, hand_vertices=resample_frames(demo.hand_vertices, t_new), joints=resample_frames(demo.joints, t_new),
        wrist_pose=pose(wrist), contact_frame=np.clip(frame, 0, t_new - 1),
        object_pose=None if demo.object_pose is None else pose(demo.object_pose),
    )


def perturb_hand(hand_cfg: SpineHandConfig, rng: np.random.Generator, cfg: AugmentConfig) -> SpineHandConfig:
    """``hand_cfg`` with scaled capsule length, joint stiffness and base radius."""

    def scale(half: float) -> float:
        return float(rng.uniform(1 - half, 1 + half))

    return dataclasses.replace(
        hand_cfg, capsule_length=hand_cfg.capsule_length * scale(cfg.capsule_length_scale),
        joint_stiffness=hand_cfg.joint_stiffness * scale(cfg.stiffness_scale),
        base_radius=hand_cfg.base_radius * scale(cfg.base_radius_scale),
    )


def augment_episodes(episodes: Sequence[Episode], cfg: AugmentConfig) -> list[Episode]:
    """``cfg.copies`` re-retargeted perturbed episodes per source episode (none when copies = 0).

    Raises:
        InputError: An episode that names no source demo or one that cannot be found
            (:func:`~softact.policy.data.resolve_demo`), or whose retarget config is invalid.
    """
    if cfg.copies == 0:
        return []
    from tqdm import tqdm

    from softact.config import config_from_dict
    from softact.demo import load_demo
    from softact.hands.spine import QuasiStaticSpineHand
    from softact.retarget import RetargetConfig, retarget

    rng = np.random.default_rng(cfg.seed)
    out: list[Episode] = []
    for ep in tqdm(episodes, desc="augment (re-retarget)", unit="demo", disable=len(episodes) * cfg.copies < 4):
        path = resolve_demo(ep)
        if path is None:
            raise InputError(f"{ep.name}: key 'demo': augmentation re-retargets the source demo, but the episode names none")
        demo = load_demo(path)
        rcfg = config_from_dict(RetargetConfig, ep.retarget_config or {}, source=f"{ep.name}: key 'config'")
        for k in range(cfg.copies):
            hand_cfg = perturb_hand(rcfg.hand, rng, cfg)
            result = retarget(perturb_demo(demo, rng, cfg), QuasiStaticSpineHand(hand_cfg), dataclasses.replace(rcfg, hand=hand_cfg),
                              demo_path=str(path))
            out.append(episode_from_result(result, f"{ep.name}#aug{k}"))
    log.info("augmentation: %d episodes from %d demos", len(out), len(episodes))
    return out
