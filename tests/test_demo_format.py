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


def _hand_mm(a: dict) -> None:
    a["hand_vertices"] = a["hand_vertices"] * 1000.0


def _all_mm(a: dict) -> None:
    for key in ("hand_vertices", "joints", "contact_point"):
        a[key] = a[key] * 1000.0
    a["wrist_pose"] = a["wrist_pose"].copy()
    a["wrist_pose"][:, :3] *= 1000.0


def _joints_mm(a: dict) -> None:
    a["joints"] = a["joints"] * 1000.0


def _hand_tiny(a: dict) -> None:
    a["hand_vertices"] = a["hand_vertices"] * 0.1


def _contacts_mm(a: dict) -> None:
    a["contact_point"] = a["contact_point"] * 1000.0


def _object_mm(a: dict) -> None:
    a["object_vertices"] = np.array([[0.0, 0, 0], [60.0, 0, 0], [0, 60.0, 0]])


def _wrist_mm(a: dict) -> None:
    a["wrist_pose"] = a["wrist_pose"].copy()
    a["wrist_pose"][:, :3] *= 1000.0
    a["wrist_pose"][:, 2] += 0.001  # frame 0 sits at the origin: move it too, so frame 0 is not the worst


def _object_pose_mm(a: dict) -> None:
    pose = np.zeros((a["hand_vertices"].shape[0], 7))
    pose[:, 2], pose[:, 3] = 50.0, 1.0  # 5 cm above the hand, given in mm
    a["object_pose"] = pose


def _forces_on_object(a: dict) -> None:
    a["contact_normal"] = np.asarray(a["contact_force"], dtype=float).copy()  # the object's outward normal here
    a["contact_force"] = -a["contact_normal"]  # the force on the object: f·n < 0


@pytest.mark.parametrize(
    ("mutate", "pattern"),
    [
        (_wrist_mm, r"key 'wrist_pose': frame \d+: the wrist position is \d.* m from the skeleton root \(joint 0 .*"
                    r"expected within 0\.05 m, positions in metres \(mm given\?\)"),
        (_object_pose_mm, r"key 'object_pose': frame \d+: the object .* is 50 m from the hand's bounding box; "
                          r"expected within 1 m, positions in metres \(mm given\?\)"),
        (_forces_on_object, r"key 'contact_force': (\d+) of \1 non-zero contact force\(s\) point into the object .*"
                            r"forces given on the object instead of on the hand\?"),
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
        (_hand_mm, r"key 'hand_vertices': hand mesh spans 100 m .*positions must be in metres \(mm given\?\)"),
        (_all_mm, r"key 'hand_vertices': hand mesh spans 1.* m .*positions must be in metres \(mm given\?\)"),
        (_joints_mm, r"key 'joints': skeleton spans .* m .*positions must be in metres \(mm given\?\)"),
        (_hand_tiny, r"key 'hand_vertices': hand mesh spans only 0.01 m .*positions must be in metres"),
        (_contacts_mm, r"key 'contact_point': \d+ of \d+ contact point\(s\) lie more than 2 cm from the hand surface"),
        (_object_mm, r"key 'object_vertices': object mesh spans 60 m .*metres \(mm given\?\)"),
    ],
)
def test_bad_input_errors(tmp_path: Path, demo_arrays: dict, mutate, pattern: str) -> None:
    """A corrupted archive raises InputError naming the file and the key."""
    mutate(demo_arrays)
    path = _write(tmp_path, demo_arrays)
    with pytest.raises(InputError, match=pattern) as info:
        load_demo(path)
    assert str(path) in str(info.value)


def test_far_contacts_warn(tmp_path: Path, demo_arrays: dict, caplog: pytest.LogCaptureFixture) -> None:
    """Some contacts 5 cm off the hand: the demo loads with a warning naming how many and how far."""
    demo_arrays["contact_point"] = demo_arrays["contact_point"].copy()
    demo_arrays["contact_point"][:3] += [0.0, 0.0, 0.10]  # the tiny hand is a 5 cm sphere: 5 cm outside it
    path = _write(tmp_path, demo_arrays)
    with caplog.at_level("WARNING", logger="softact.demo"):
        demo = load_demo(path)
    assert demo.contact_point.shape[0] == demo_arrays["contact_frame"].shape[0]
    msg = " ".join(r.getMessage() for r in caplog.records)
    assert str(path) in msg and "key 'contact_point': 3 of" in msg and "more than 2 cm" in msg
    assert "farthest: contact" in msg


def test_near_contacts_do_not_warn(tmp_path: Path, demo_arrays: dict, caplog: pytest.LogCaptureFixture) -> None:
    """Contacts on the hand surface (within 2 cm) load without a warning."""
    with caplog.at_level("WARNING", logger="softact.demo"):
        load_demo(_write(tmp_path, demo_arrays))
    assert not [r for r in caplog.records if r.levelname == "WARNING"]


def test_contact_surface_distance_matches_sampling() -> None:
    """The point-to-triangle distance equals a dense sampling of the triangle (to its spacing) and never exceeds it."""
    from softact.demo import _point_triangle_distance

    rng = np.random.default_rng(3)
    tri = rng.normal(size=(4, 3, 3)) * 0.05
    pts = rng.normal(size=(50, 3)) * 0.08
    got = _point_triangle_distance(pts, tri[:, 0], tri[:, 1], tri[:, 2])
    u, v = np.meshgrid(np.linspace(0, 1, 301), np.linspace(0, 1, 301))
    keep = u + v <= 1
    u, v = u[keep], v[keep]
    for f in range(4):
        samples = tri[f, 0] + u[:, None] * (tri[f, 1] - tri[f, 0]) + v[:, None] * (tri[f, 2] - tri[f, 0])
        brute = np.linalg.norm(pts[:, None] - samples[None], axis=-1).min(axis=1)
        assert np.all(got[:, f] <= brute + 1e-12)
        np.testing.assert_allclose(got[:, f], brute, atol=5e-4)


def test_shipped_and_generated_demos_pass_plausibility() -> None:
    """Every shipped demo and every generated task × hand template is well inside the size and contact bounds."""
    from softact.demo import (
        CONTACT_DISTANCE_MAX,
        HAND_EXTENT_RANGE,
        WRIST_ROOT_DISTANCE_MAX,
        contact_surface_distance,
        validate_arrays,
    )
    from softact.synth import make_demo

    demos = [load_demo(p) for p in sorted((Path(__file__).resolve().parents[1] / "demos").glob("*.npz"))]
    assert len(demos) == 4
    for hand in ("template", "small"):
        for task in ("power_grasp_cylinder", "tripod_pinch_sphere", "bulb_twist", "box_reorient"):
            demos.append(make_demo(task, hand=hand, fps=10.0, duration=1.0, seed=0))
    lo, hi = HAND_EXTENT_RANGE
    for d in demos:
        for pos in (d.hand_vertices, d.joints):
            side = np.ptp(pos, axis=1).max(axis=1)
            assert side.min() > 3 * lo and side.max() < hi / 4, d.task
        dist = contact_surface_distance(d.hand_vertices, d.hand_faces, d.contact_frame, d.contact_point)
        assert dist.max() < CONTACT_DISTANCE_MAX / 10, d.task
        root = int(np.flatnonzero(d.joint_parents < 0)[0])
        assert np.linalg.norm(d.wrist_pose[:, :3] - d.joints[:, root], axis=1).max() < WRIST_ROOT_DISTANCE_MAX / 10, d.task
        assert np.all(np.einsum("ij,ij->i", d.contact_force, d.extras["contact_normal"]) > 0), d.task
        validate_arrays(d.to_arrays(), source=str(d.task))  # the generated ones too


def test_consistent_wrist_object_and_force_directions_load(tmp_path: Path, demo_arrays: dict) -> None:
    """A wrist at the root, an object 5 cm from the hand and forces on the hand along the object normal (one reversed) load."""
    pose = np.zeros((demo_arrays["hand_vertices"].shape[0], 7))
    pose[:, 2], pose[:, 3] = 0.05, 1.0
    demo_arrays["object_pose"] = pose
    normal = np.asarray(demo_arrays["contact_force"], dtype=float).copy()
    normal[0] *= -1.0  # a minority of contacts may pull (f·n < 0)
    demo_arrays["contact_normal"] = normal
    demo = load_demo(_write(tmp_path, demo_arrays))
    assert demo.object_pose is not None and "contact_normal" in demo.extras


def test_text_file_is_not_npz(tmp_path: Path) -> None:
    """A text file passed as a demo is reported as not an .npz (zip) archive, not as pickled data."""
    path = tmp_path / "notes.npz"
    path.write_text("time,x,y\n0,1,2\n")
    with pytest.raises(InputError) as info:
        load_demo(path)
    msg = str(info.value)
    assert str(path) in msg and "not an .npz (zip) archive" in msg and "text file" in msg
    assert "pickle" not in msg
    npy = tmp_path / "single.npz"
    with open(npy, "wb") as f:
        np.save(f, np.zeros(3))
    with pytest.raises(InputError, match=r"not an \.npz \(zip\) archive: it is a single-array \.npy file"):
        load_demo(npy)


def test_unreadable_file(tmp_path: Path) -> None:
    """A file that is not an npz archive gives a clear error."""
    path = tmp_path / "junk.npz"
    path.write_bytes(b"not a zip")
    with pytest.raises(InputError, match=r"not an \.npz \(zip\) archive"):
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
