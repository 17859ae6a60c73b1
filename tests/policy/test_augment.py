"""Augmentation by re-retargeting perturbed demos."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.demo import save_demo
from softact.errors import InputError
from softact.geometry import quat_to_matrix
from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
from softact.policy.augment import augment_episodes, offset_wrist, perturb_demo, resample_frames
from softact.policy.config import AugmentConfig
from softact.policy.data import episode_from_result
from softact.retarget import RetargetConfig, retarget
from softact.retarget.stage1 import fingertip_envelopes
from tests.meshes import tiny_demo

from .helpers import episodes


def test_resample_identity_and_quaternions(rng: np.random.Generator) -> None:
    """Same frame count is the identity; resampled quaternions are unit and between their neighbours."""
    x = rng.normal(size=(7, 3))
    np.testing.assert_allclose(resample_frames(x, 7), x)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    r = resample_frames(q, 9, quaternion=True)
    np.testing.assert_allclose(np.linalg.norm(r, axis=1), 1.0)
    np.testing.assert_allclose(np.abs(np.sum(r[::2] * q, axis=1)), 1.0, atol=1e-12)


def test_wrist_offset_moves_envelopes_by_the_inverse_transform() -> None:
    """Offsetting the wrist by (t, R) maps wrist-frame fingertips p to Rᵀ(p − t)."""
    demo = tiny_demo(frames=6)
    angle = 0.3
    rot = np.array([[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]])
    trans = np.array([0.004, -0.002, 0.003])
    moved = offset_wrist(demo.wrist_pose, trans, rot)
    np.testing.assert_allclose(quat_to_matrix(moved[:, 3:]), quat_to_matrix(demo.wrist_pose[:, 3:]) @ rot, atol=1e-12)
    before = fingertip_envelopes(demo)
    import dataclasses

    after = fingertip_envelopes(dataclasses.replace(demo, wrist_pose=moved))
    np.testing.assert_allclose(after, (before - trans) @ rot, atol=1e-12)


def test_perturbed_demo_is_valid_and_time_scaled(rng: np.random.Generator) -> None:
    """A perturbed demo passes validation, with frames scaled within the configured range."""
    from softact.demo import validate_arrays

    demo = tiny_demo(frames=20)
    cfg = AugmentConfig(copies=1, time_scale=0.2)
    for _ in range(5):
        d = perturb_demo(demo, rng, cfg)
        validate_arrays({k: np.asarray(v) for k, v in d.to_arrays().items()})
        assert 20 / 1.2 - 1 <= d.num_frames <= 20 / 0.8 + 1


def test_augment_episodes_re_retargets(tmp_path: Path) -> None:
    """copies=2 gives two new episodes per demo, each a different hand/EE retargeting of it."""
    path = save_demo(tiny_demo(frames=12), tmp_path / "d.npz")
    hand_cfg = SpineHandConfig(num_fingers=2, num_capsules=3, capsule_length=0.02)
    rcfg = RetargetConfig(hand=hand_cfg)
    src = episode_from_result(retarget(tiny_demo(frames=12), QuasiStaticSpineHand(hand_cfg), rcfg, demo_path=str(path)), "src.npz")
    out = augment_episodes([src], AugmentConfig(copies=2, seed=1, time_scale=0.0))
    assert [e.name for e in out] == ["src.npz#aug0", "src.npz#aug1"]
    for e in out:
        assert e.actuation.shape == src.actuation.shape
        assert not np.allclose(e.fingertip_reference, src.fingertip_reference)
        assert e.hand["capsule_length"] != hand_cfg.capsule_length
    assert augment_episodes([src], AugmentConfig(copies=0)) == []


def test_augment_needs_the_demo() -> None:
    """Episodes without a readable source demo cannot be augmented; the error names the key."""
    with pytest.raises(InputError, match="key 'demo'"):
        augment_episodes(episodes(1), AugmentConfig(copies=1))
