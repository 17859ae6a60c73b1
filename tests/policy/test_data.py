"""Episodes, features, padded windows, split and file errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.errors import InputError
from softact.fileio import save_npz_atomic
from softact.policy.data import (
    WindowDataset, episode_actions, episode_observations, load_episode, pose_features, resolve_features, split_episodes,
    window_starts,
)
from softact.policy.synthetic import episode_arrays

from .helpers import episodes, write_episodes


def test_file_round_trip(tmp_path: Path) -> None:
    """A written softact-retarget/1 file reads back the same arrays."""
    ep = episodes(1)[0]
    path = write_episodes(tmp_path, [ep])[0]
    back = load_episode(path)
    np.testing.assert_array_equal(back.actuation, ep.actuation)
    np.testing.assert_array_equal(back.object_pose, ep.object_pose)
    assert back.hand == ep.hand and back.task == ep.task


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (lambda a: a.update(format=np.array("softact-demo/1")), "key 'format'"),
        (lambda a: a.pop("actuation"), "missing required key 'actuation'"),
        (lambda a: a.update(fingertip_actual=a["fingertip_actual"][:, :1]), "key 'fingertip_actual'.*N_f=2"),
        (lambda a: a.update(ee_pose=np.where(np.arange(7) == 3, np.nan, a["ee_pose"])), "key 'ee_pose': non-finite"),
        (lambda a: a.update(fps=np.array(-1.0)), "key 'fps'"),
        (lambda a: a.update(ee_pose=a["ee_pose"] * 2), "quaternion"),
    ],
)
def test_bad_files_name_file_and_key(tmp_path: Path, mutate: object, match: str) -> None:
    """Broken files raise InputError naming the file and the key."""
    arrays = episode_arrays(episodes(1)[0])
    mutate(arrays)  # type: ignore[operator]
    path = save_npz_atomic(tmp_path / "bad.npz", arrays)
    with pytest.raises(InputError, match=match) as info:
        load_episode(path)
    assert str(path) in str(info.value)


def test_actuation_dim_checked_against_files_hand(tmp_path: Path) -> None:
    """An actuation whose last axis disagrees with the file's own hand actuation_dim is rejected at load time."""
    arrays = episode_arrays(episodes(1)[0])
    a = int(arrays["actuation"].shape[2])
    arrays["actuation"] = arrays["actuation"][..., : a - 1]
    path = save_npz_atomic(tmp_path / "bad.retarget.npz", arrays)
    with pytest.raises(InputError, match=r"key 'actuation': expected shape \[T,N_f,A\] with A=%d \(actuation_dim of the file's hand\), got \[\d+, \d+, %d\]" % (a, a - 1)) as info:
        load_episode(path)
    assert str(path) in str(info.value)


def test_frame_count_mismatch_lists_all_keys(tmp_path: Path) -> None:
    """A truncated actuation names every key's frame count and the odd key instead of blaming a correct one."""
    arrays = episode_arrays(episodes(1)[0])
    t = int(arrays["actuation"].shape[0])
    arrays["actuation"] = arrays["actuation"][: t - 4]
    path = save_npz_atomic(tmp_path / "bad.retarget.npz", arrays)
    with pytest.raises(InputError, match=r"frame counts differ: actuation %d, fingertip_actual %d, .*differing: actuation\)" % (t - 4, t)) as info:
        load_episode(path)
    assert str(path) in str(info.value)


def test_missing_file_is_clear(tmp_path: Path) -> None:
    """A missing path is reported as such."""
    with pytest.raises(InputError, match="no such file"):
        load_episode(tmp_path / "nope.npz")


def test_observation_is_state_before_action() -> None:
    """obs at frame t holds the previous command and its fingertips; action t is command t."""
    ep = episodes(1)[0]
    layout = resolve_features(("actuation", "fingertip_actual", "ee_pose", "object_pose"), [ep])
    assert [d for _, d in layout] == [8, 6, 9, 9]
    obs, act = episode_observations(ep, layout), episode_actions(ep)
    np.testing.assert_array_equal(obs[5, :8], ep.actuation[4].ravel())
    np.testing.assert_array_equal(obs[5, 8:14], ep.fingertip_actual[4].ravel())
    np.testing.assert_array_equal(obs[5, 14:23], pose_features(ep.ee_pose[5]))
    np.testing.assert_array_equal(obs[0, :8], ep.actuation[0].ravel())
    np.testing.assert_array_equal(act[5], ep.actuation[5].ravel())


def test_pose_features_are_continuous_through_quaternion_sign_flip() -> None:
    """q and -q give the same 6-D feature (scipy's rotation matrix columns); a w = 0 crossing does not jump."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    pose = np.concatenate([rng.normal(size=(5, 3)), q], axis=1)
    feat = pose_features(pose)
    mat = Rotation.from_quat(q[:, [1, 2, 3, 0]]).as_matrix()  # scipy: (x, y, z, w)
    np.testing.assert_allclose(feat[:, 3:6], mat[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(feat[:, 6:9], mat[:, :, 1], atol=1e-12)
    flipped = pose.copy()
    flipped[:, 3:] *= -1
    np.testing.assert_allclose(pose_features(flipped), feat, atol=1e-12)
    # A slow rotation through 180 deg about x, stored with w >= 0: the quaternion jumps, the feature does not.
    ang = np.linspace(np.pi - 0.1, np.pi + 0.1, 21)
    quat = np.stack([np.cos(ang / 2), np.sin(ang / 2), 0 * ang, 0 * ang], axis=1)
    quat *= np.where(quat[:, :1] < 0, -1.0, 1.0)
    path = pose_features(np.concatenate([np.zeros((21, 3)), quat], axis=1))
    assert np.abs(np.diff(quat, axis=0)).max() > 1.0
    assert np.abs(np.diff(path, axis=0)).max() < 0.02


def test_object_pose_dropped_when_any_episode_lacks_it() -> None:
    """object_pose is used only when every episode has it."""
    eps = episodes(1) + episodes(1, seed=1, with_object=False)
    names = [n for n, _ in resolve_features(("actuation", "object_pose"), eps)]
    assert names == ["actuation"]


def test_windows_match_brute_force_padding() -> None:
    """Every window equals the edge-padded slice computed by hand, and the count matches DP's sampler."""
    eps = episodes(2, frames=11)
    layout = resolve_features(("actuation", "ee_pose"), eps)
    ds = WindowDataset(eps, layout, horizon=8, n_obs_steps=2, n_action_steps=4)
    starts = window_starts(11, 8, 2, 4)
    assert starts[0] == -1 and starts[-1] == 11 - 8 + 4 - 1
    assert len(ds) == 2 * len(starts)
    for w in range(len(ds)):
        e = int(ds.episode_of_window[w])
        s = int(starts[w - e * len(starts)])
        frames = [min(max(s + k, 0), 10) for k in range(8)]
        obs, act = ds.window(w)
        np.testing.assert_array_equal(act, episode_actions(eps[e])[frames].astype(np.float32))
        np.testing.assert_array_equal(obs, episode_observations(eps[e], layout)[frames[:2]].astype(np.float32))


def test_mixed_hands_rejected() -> None:
    """Episodes of different actuation layouts cannot share a policy."""
    eps = episodes(2)
    eps[1].actuation = eps[1].actuation[:, :, :2]
    with pytest.raises(InputError, match="hand layout"):
        resolve_features(("actuation",), eps)


def test_episode_split_is_disjoint_and_seeded() -> None:
    """Train/val are disjoint, cover all episodes, keep >= 1 of each and repeat with the seed."""
    tr, va = split_episodes(10, 0.2, seed=3)
    assert sorted(tr + va) == list(range(10)) and len(va) == 2
    assert (tr, va) == split_episodes(10, 0.2, seed=3)
    assert split_episodes(2, 0.01, 0)[1] and split_episodes(2, 0.99, 0)[0]
    assert split_episodes(1, 0.5, 0) == ([0], [])


def test_training_episodes_may_mix_perturbed_hands_not_model_kinds() -> None:
    """Augmented copies' perturbed hand fields are accepted; another hand model kind is refused naming the key."""
    from softact.policy.data import check_training_episodes

    eps = episodes(3)
    eps[1].hand = dict(eps[1].hand or {}, capsule_length=0.025, joint_stiffness=0.3)
    check_training_episodes(eps)
    eps[2].hand = dict(eps[2].hand or {}, model="SimSoftHand")
    with pytest.raises(InputError, match=r"ep2: key 'hand': model 'SimSoftHand', but ep0 has 'QuasiStaticSpineHand'"):
        check_training_episodes(eps)
