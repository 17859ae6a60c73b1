"""Tests of the scripted virtual demos: format, physics of the contact forces, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from softact.demo import load_demo, save_demo
from softact.errors import InputError
from softact.synth import make_demo
from softact.synth.contacts import GRAVITY, solve_contact_forces
from softact.synth.tasks import task_spec


@pytest.fixture(scope="module")
def power_demo():
    """A short power grasp with the small hand."""
    return make_demo("power_grasp_cylinder", hand="small", fps=60.0, duration=3.0, seed=0)


def _held_static_frames(demo) -> np.ndarray:
    phase_names = str(demo.extras["phase_names"]).split(",")
    phase = np.asarray(demo.extras["phase"])
    return np.flatnonzero(phase == phase_names.index("hold"))


def _wrench_on_object(demo, t: int) -> tuple[np.ndarray, np.ndarray]:
    pts, f_hand = demo.contacts_at(t)
    f_obj = -np.asarray(f_hand, dtype=np.float64)
    com = demo.object_pose[t, :3]
    return f_obj.sum(axis=0), np.cross(np.asarray(pts, dtype=np.float64) - com, f_obj).sum(axis=0)


def test_demo_round_trips_through_the_loader(power_demo, tmp_path):
    """The demo saves and loads as softact-demo/1 with the documented extras."""
    path = tmp_path / "d.npz"
    save_demo(power_demo, path)
    back = load_demo(path)
    assert back.task == "power_grasp_cylinder"
    assert back.hand_vertices.shape == (180, power_demo.num_vertices, 3)
    assert float(back.extras["object_mass"]) == pytest.approx(0.3)
    assert str(back.extras["object_kind"]) == "cylinder"
    assert back.object_pose.shape == (180, 7)


def test_static_hold_balances_weight(power_demo):
    """On static hold frames the contact forces balance gravity (<2 %) with ~zero net torque."""
    m = float(power_demo.extras["object_mass"])
    weight = m * np.linalg.norm(GRAVITY)
    frames = _held_static_frames(power_demo)
    assert len(frames) > 3
    for t in frames:
        force, torque = _wrench_on_object(power_demo, t)
        assert np.linalg.norm(force + m * GRAVITY) < 0.02 * weight
        assert np.linalg.norm(torque) < 0.02 * weight * 0.05


def test_forces_obey_newton_during_lift(power_demo):
    """While the hand carries the object (lift, hold, place), Σf + m·g = m·a (finite differences)."""
    m = float(power_demo.extras["object_mass"])
    dt = 1.0 / power_demo.fps
    z = power_demo.object_pose[:, :3]
    acc = np.zeros_like(z)
    acc[1:-1] = (z[2:] - 2 * z[1:-1] + z[:-2]) / dt**2
    supported = np.asarray(power_demo.extras["object_supported"]).astype(bool)
    phase = np.asarray(power_demo.extras["phase"])
    same = np.zeros_like(supported)
    same[1:-1] = (phase[:-2] == phase[1:-1]) & (phase[2:] == phase[1:-1])  # FD stencil inside one phase
    held = np.flatnonzero(~supported & same)
    assert np.abs(acc[held]).max() > 1.0  # the check sees real accelerations
    for t in held:
        force, _ = _wrench_on_object(power_demo, t)
        assert np.linalg.norm(force + m * GRAVITY - m * acc[t]) < 0.02 * m * 9.81 + 0.03 * m * np.linalg.norm(acc[t])


def test_forces_inside_friction_cones(power_demo):
    """Every contact force pushes into the hand within the μ = 0.8 friction cone."""
    n = np.asarray(power_demo.extras["contact_normal"], dtype=np.float64)
    f_hand = np.asarray(power_demo.contact_force, dtype=np.float64)
    normal = np.einsum("ij,ij->i", f_hand, n)  # object pushes the hand along its outward normal
    tangential = np.linalg.norm(f_hand - normal[:, None] * n, axis=1)
    assert np.all(normal > 0)
    assert np.all(tangential <= 0.8 * normal + 1e-4)


def test_contacts_on_hand_and_object_surfaces(power_demo):
    """Contact points are on the hand surface (≤1 mm from a hand vertex) and within 3 mm of the object."""
    spec = task_spec("power_grasp_cylinder")
    for t in np.unique(power_demo.contact_frame)[::5]:
        pts, _ = power_demo.contacts_at(t)
        verts = power_demo.hand_vertices[t]
        d_hand = np.min(np.linalg.norm(verts[None] - pts[:, None], axis=2), axis=1)
        assert np.all(d_hand <= 1e-3)
        pose = power_demo.object_pose[t]
        rot = Rotation.from_quat([pose[4], pose[5], pose[6], pose[3]]).as_matrix()
        local = (pts - pose[:3]) @ rot
        assert np.all(np.abs(spec.obj.sdf(local)) < 3e-3)


def test_approach_and_release_have_no_contacts(power_demo):
    """Approach and the end of the release have no contacts; the hold has contacts on ≥4 labels."""
    assert power_demo.contact_frame.min() > 20
    assert power_demo.contact_frame.max() < power_demo.num_frames - 5
    t = _held_static_frames(power_demo)[-1]
    vid = np.asarray(power_demo.extras["contact_vertex"])[power_demo.contact_frame == t]
    assert len(set(power_demo.vertex_finger[vid].tolist())) >= 4


def test_make_demo_is_deterministic(power_demo):
    """The same seed gives identical arrays; another seed changes the approach only."""
    again = make_demo("power_grasp_cylinder", hand="small", fps=60.0, duration=3.0, seed=0)
    assert np.array_equal(again.hand_vertices, power_demo.hand_vertices)
    assert np.array_equal(again.contact_force, power_demo.contact_force)
    other = make_demo("power_grasp_cylinder", hand="small", fps=30.0, duration=3.0, seed=1)
    first = make_demo("power_grasp_cylinder", hand="small", fps=30.0, duration=3.0, seed=0)
    assert not np.array_equal(other.hand_vertices[0], first.hand_vertices[0])


def test_bad_arguments():
    """Unknown tasks and out-of-range fps/duration raise InputError naming the argument."""
    with pytest.raises(InputError, match="unknown task"):
        make_demo("juggle", hand="small")
    with pytest.raises(InputError, match="fps"):
        make_demo("power_grasp_cylinder", hand="small", fps=1.0)
    with pytest.raises(InputError, match="duration"):
        make_demo("power_grasp_cylinder", hand="small", duration=100.0)


def test_solver_antipodal_pinch_is_exact():
    """Two antipodal contacts holding a weight: symmetric normal ≥ squeeze, friction carries m·g."""
    pts = np.array([[0.02, 0.0, 0.0], [-0.02, 0.0, 0.0]])
    nrm = np.array([[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]])
    m = 0.1
    f, res = solve_contact_forces(pts, nrm, np.zeros(3), np.concatenate([-m * GRAVITY, np.zeros(3)]), min_normal_force=1.0)
    assert res < 1e-3
    assert np.allclose(f.sum(axis=0), -m * GRAVITY, atol=1e-3)
    fn = -np.einsum("ij,ij->i", f, nrm)
    assert np.all(fn >= 1.0 - 1e-9)
    assert np.allclose(f[:, 2], m * 9.81 / 2, atol=1e-3)  # symmetric split of the weight


def test_solver_forces_in_cone_on_random_problems(rng):
    """On random force-closure contact sets the solver meets the wrench and stays in the cones."""
    for _ in range(5):
        dirs = rng.standard_normal((8, 3))
        nrm = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
        pts = 0.03 * nrm
        w = np.concatenate([rng.normal(size=3), 0.01 * rng.normal(size=3)])
        f, res = solve_contact_forces(pts, nrm, np.zeros(3), w, min_normal_force=0.2)
        assert res < 1e-2 * np.linalg.norm(w[:3])
        fn = -np.einsum("ij,ij->i", f, nrm)
        ft = np.linalg.norm(f + fn[:, None] * nrm, axis=1)
        assert np.all(fn >= 0.2 - 1e-9) and np.all(ft <= 0.8 * fn + 1e-9)


@pytest.mark.slow
def test_jittered_hands_make_balanced_demos():
    """Seeded, jittered and rescaled hands give balanced holds for every task."""
    from softact.synth import HandShapeConfig, make_hand
    from softact.synth.tasks import TASKS

    for seed in range(3):
        hand = make_hand(HandShapeConfig(num_vertices=800, jitter=0.04, seed=seed, scale=0.9 + 0.1 * seed))
        for task in TASKS:
            demo = make_demo(task, hand=hand, fps=30.0, duration=2.0)
            m = float(demo.extras["object_mass"])
            for t in _held_static_frames(demo):
                force, _ = _wrench_on_object(demo, t)
                assert np.linalg.norm(force + m * GRAVITY) < 0.02 * m * 9.81


def test_only_penetration_means_no_grasp(monkeypatch: pytest.MonkeyPatch) -> None:
    """_close_all turns a FingerPenetrationError into "no grasp here" (None) but lets any other ValueError through."""
    from softact.synth import virtual_demo
    from softact.synth.grasp import FingerPenetrationError

    spec = task_spec("power_grasp_cylinder")
    assert [f for f in spec.closing_fingers if f != 0]  # a non-thumb finger closes first (no template needed)

    def penetrates(*args, **kwargs):
        raise FingerPenetrationError("finger 1 penetrates the object in the open pose")

    def broken(*args, **kwargs):
        raise ValueError("an unrelated bug")

    monkeypatch.setattr(virtual_demo, "close_finger", penetrates)
    assert virtual_demo._close_all(spec, None, np.zeros(3)) is None
    monkeypatch.setattr(virtual_demo, "close_finger", broken)
    with pytest.raises(ValueError, match="unrelated bug"):
        virtual_demo._close_all(spec, None, np.zeros(3))
