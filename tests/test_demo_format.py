"""softact-demo/1 loading: every class of bad input names the file and key; the CLI writes nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from softact.cli import main
from softact.demo import load_demo, save_demo
from softact.errors import InputError
from tests.meshes import tiny_demo


@pytest.fixture
def demo_arrays() -> dict[str, np.ndarray]:
    """The archive contents of a valid tiny demo."""
    return {k: np.asarray(v) for k, v in tiny_demo().to_arrays().items()}


def _write(tmp_path: Path, arrays: dict[str, np.ndarray]) -> Path:
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


def test_round_trip(tmp_path: Path) -> None:
    """save_demo then load_demo reproduces the arrays."""
    demo = tiny_demo()
    path = save_demo(demo, tmp_path / "d.npz")
    back = load_demo(path)
    np.testing.assert_array_equal(back.hand_vertices, demo.hand_vertices)
    np.testing.assert_array_equal(back.contact_frame, demo.contact_frame)
    assert back.task == "tiny" and back.fps == 30.0


def _missing(a: dict) -> None:
    del a["contact_force"]


def _shape(a: dict) -> None:
    a["joints"] = a["joints"][:, :, :2]


def _nan(a: dict) -> None:
    a["hand_vertices"] = a["hand_vertices"].copy()
    a["hand_vertices"][3, 7, 1] = np.nan


def _index(a: dict) -> None:
    a["hand_faces"] = a["hand_faces"].copy()
    a["hand_faces"][0, 0] = 10_000


def _frame(a: dict) -> None:
    a["contact_frame"] = a["contact_frame"] + 100


def _tag(a: dict) -> None:
    a["format"] = np.array("softact-demo/0")


def _dtype(a: dict) -> None:
    a["hand_faces"] = a["hand_faces"].astype(float)


def _quat(a: dict) -> None:
    a["wrist_pose"] = a["wrist_pose"].copy()
    a["wrist_pose"][2, 3:] = [2.0, 0, 0, 0]


def _self_parent(a: dict) -> None:
    a["joint_parents"] = a["joint_parents"].copy()
    a["joint_parents"][3] = 3


def _cycle(a: dict) -> None:
    p = a["joint_parents"].copy()
    child = int(np.flatnonzero(p >= 0)[-1])  # a joint and its parent point at each other
    p[p[child]] = child
    a["joint_parents"] = p


def _two_roots(a: dict) -> None:
    a["joint_parents"] = a["joint_parents"].copy()
    a["joint_parents"][np.flatnonzero(a["joint_parents"] >= 0)[0]] = -1


def _duplicate_tip(a: dict) -> None:
    a["fingertip_joints"] = a["fingertip_joints"].copy()
    a["fingertip_joints"][1] = a["fingertip_joints"][0]


def _normal_shape(a: dict) -> None:
    a["contact_normal"] = np.ones((a["contact_point"].shape[0], 2))


def _normal_zero(a: dict) -> None:
    a["contact_normal"] = np.zeros_like(a["contact_point"])


def _vertex_range(a: dict) -> None:
    a["contact_vertex"] = np.full(a["contact_frame"].shape, a["hand_vertices"].shape[1])


def _vertex_dtype(a: dict) -> None:
    a["contact_vertex"] = np.zeros(a["contact_frame"].shape, dtype=float)


@pytest.mark.parametrize(
    ("mutate", "pattern"),
    [
        (_missing, r"missing required key 'contact_force'"),
        (_shape, r"key 'joints': expected shape \[T,J,3\]"),
        (_nan, r"key 'hand_vertices': non-finite value .* at index \[3, 7, 1\]"),
        (_index, r"key 'hand_faces': index 10000 out of range"),
        (_frame, r"key 'contact_frame': index \d+ out of range: expected frame indices"),
        (_tag, r"key 'format': expected 'softact-demo/1'"),
        (_dtype, r"key 'hand_faces': expected integer array"),
        (_quat, r"key 'wrist_pose': frame 2: quaternion"),
        (_self_parent, r"key 'joint_parents': joint \d+ does not reach the root: the parents form a cycle"),
        (_cycle, r"key 'joint_parents': joint \d+ does not reach the root: the parents form a cycle"),
        (_two_roots, r"key 'joint_parents': expected a tree with exactly one root \(parent −1\), got 2 roots"),
        (_duplicate_tip, r"key 'fingertip_joints': joint \d+ is listed for more than one finger"),
        (_normal_shape, r"key 'contact_normal': expected shape \[K,3\]"),
        (_normal_zero, r"key 'contact_normal': contact 0: zero-length normal"),
        (_vertex_range, r"key 'contact_vertex': index \d+ out of range: expected hand vertex indices"),
        (_vertex_dtype, r"key 'contact_vertex': expected integer array \[K\]"),
    ],
)
def test_bad_input_errors(tmp_path: Path, demo_arrays: dict, mutate, pattern: str) -> None:
    """A corrupted archive raises InputError naming the file and the key."""
    mutate(demo_arrays)
    path = _write(tmp_path, demo_arrays)
    with pytest.raises(InputError, match=pattern) as info:
        load_demo(path)
    assert str(path) in str(info.value)


def test_unreadable_file(tmp_path: Path) -> None:
    """A file that is not an npz archive gives a clear error."""
    path = tmp_path / "junk.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="cannot read"):
        load_demo(path)
    with pytest.raises(InputError, match="no such file"):
        load_demo(tmp_path / "absent.npz")


def test_cli_bad_input_writes_nothing(tmp_path: Path, demo_arrays: dict, capsys: pytest.CaptureFixture[str]) -> None:
    """`softact retarget` on a bad demo exits 2 with the message and leaves no output file."""
    _nan(demo_arrays)
    path = _write(tmp_path, demo_arrays)
    out = tmp_path / "out.npz"
    assert main(["retarget", str(path), "-o", str(out)]) == 2
    assert "hand_vertices" in capsys.readouterr().err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.npz"]


def test_cli_bad_config_field(tmp_path: Path) -> None:
    """An unknown or invalid config override is rejected with the field named."""
    path = save_demo(tiny_demo(), tmp_path / "d.npz")
    with pytest.raises(SystemExit):
        main(["retarget", str(path), "--method", "nope"])
    assert main(["retarget", str(path), "--set", "stage2.delta_max=-1"]) == 2
    assert main(["retarget", str(path), "--set", "stage3.x=1"]) == 2
    assert not (tmp_path / "d.retarget.npz").exists()
