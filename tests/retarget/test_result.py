"""softact-retarget/1 loading: malformed files raise InputError naming the file and key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.errors import InputError
from softact.retarget import load_result, retarget
from tests.meshes import tiny_demo


@pytest.fixture(scope="module")
def result_arrays(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    """The archive contents of a valid retarget result of the tiny demo."""
    path = retarget(tiny_demo()).save(tmp_path_factory.mktemp("res") / "r.npz")
    with np.load(path) as data:
        return {k: data[k] for k in data.files}


def _write(tmp_path: Path, arrays: dict[str, np.ndarray], **changes: np.ndarray) -> Path:
    path = tmp_path / "bad.retarget.npz"
    np.savez(path, **{**arrays, **changes})
    return path


def test_valid_result_loads(tmp_path: Path, result_arrays: dict[str, np.ndarray]) -> None:
    """The unchanged archive loads with its hand and config as dicts."""
    res = load_result(_write(tmp_path, result_arrays))
    assert isinstance(res.hand, dict) and res.config["method"] == "softact"


@pytest.mark.parametrize(
    ("key", "value", "pattern"),
    [
        ("hand", np.array("{not json"), r"key 'hand': not valid JSON"),
        ("config", np.array("[1, 2]"), r"key 'config': expected a JSON object, got list"),
        ("config", np.array(3), r"key 'config': expected a JSON object string"),
    ],
)
def test_bad_json_keys_raise_input_error(tmp_path: Path, result_arrays: dict, key: str, value: np.ndarray, pattern: str) -> None:
    """Malformed hand/config JSON raises InputError naming the file and the key (not a JSONDecodeError)."""
    path = _write(tmp_path, result_arrays, **{key: value})
    with pytest.raises(InputError, match=pattern) as info:
        load_result(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("key", "mutate", "pattern"),
    [
        ("finger_mapping", lambda a: a.astype(float), r"key 'finger_mapping': expected an integer array"),
        ("finger_mapping", lambda a: a + 5, r"key 'finger_mapping': index \d+ out of range: expected human finger labels in \[0, 4\]"),
        ("finger_mapping", lambda a: a - 10, r"key 'finger_mapping': index -\d+ out of range"),
        ("finger_allocation", lambda a: a - 9, r"key 'finger_allocation': expected counts >= 0"),
        ("actuation", lambda a: np.where(np.arange(a.size).reshape(a.shape) == 7, np.nan, a), r"key 'actuation': non-finite value"),
        ("ee_pose", lambda a: a.astype(str), r"key 'ee_pose': expected a float array"),
        ("fps", lambda a: np.array(np.nan), r"key 'fps': expected a finite value > 0, 1/s, got nan"),
        ("fps", lambda a: np.array(0.0), r"key 'fps': expected a finite value > 0, 1/s, got 0.0"),
        ("alignment_scale", lambda a: np.array(-1.0), r"key 'alignment_scale': expected a finite value > 0"),
    ],
)
def test_bad_arrays_raise_input_error(tmp_path: Path, result_arrays: dict, key: str, mutate, pattern: str) -> None:
    """Wrong dtypes, out-of-range finger labels (which the summary indexes) and NaNs are rejected naming file and key."""
    path = _write(tmp_path, result_arrays, **{key: mutate(result_arrays[key])})
    with pytest.raises(InputError, match=pattern) as info:
        load_result(path)
    assert str(path) in str(info.value)


@pytest.mark.parametrize(
    ("key", "mutate", "pattern"),
    [
        ("actuation", lambda a: a[..., :10], r"key 'actuation': expected shape \[T,N,A\] with .*A=\d+ .*actuation_dim.*got \[\d+, \d+, 10\]"),
        ("force_feedforward", lambda a: a[..., :10], r"key 'force_feedforward': expected shape \[T,N,A\] .*actuation_dim"),
        ("finger_mapping", lambda a: a[:1], r"key 'finger_mapping': expected shape \[N\] with N=\d+ \(N = the file's hand num_fingers\), got \[1\]"),
        ("tracking_rmse", lambda a: a[:1], r"key 'tracking_rmse': expected shape \[N\] with N=\d+ \(N = the file's hand num_fingers"),
    ],
)
def test_per_finger_shapes_checked_against_hand(tmp_path: Path, result_arrays: dict, key: str, mutate, pattern: str) -> None:
    """A per-finger key whose N_f or A disagrees with the file's own hand JSON is rejected naming file, key and shape."""
    path = _write(tmp_path, result_arrays, **{key: mutate(result_arrays[key])})
    with pytest.raises(InputError, match=pattern) as info:
        load_result(path)
    assert str(path) in str(info.value)


def test_consistent_arrays_but_wrong_hand_rejected(tmp_path: Path, result_arrays: dict) -> None:
    """Arrays that agree among themselves but not with the hand's actuation_dim are rejected (not left for eval)."""
    cut = {k: result_arrays[k][..., :10] for k in ("actuation", "force_feedforward") if k in result_arrays}
    path = _write(tmp_path, result_arrays, **cut)
    with pytest.raises(InputError, match=r"key 'actuation': .*actuation_dim"):
        load_result(path)


def test_frame_count_mismatch_names_every_key(tmp_path: Path, result_arrays: dict) -> None:
    """A truncated per-frame key gives the frame count of each key and names the odd one, not a correct key."""
    t = result_arrays["actuation"].shape[0]
    path = _write(tmp_path, result_arrays, actuation=result_arrays["actuation"][: t - 2])
    with pytest.raises(InputError, match=r"frame counts differ: .*fingertip_actual %d, actuation %d.*differing: actuation\)" % (t, t - 2)) as info:
        load_result(path)
    assert str(path) in str(info.value)
