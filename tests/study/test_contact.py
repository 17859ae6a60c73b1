"""The quasi-static pad contact model and the task-success test, on configurations with known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from softact.demo import load_demo
from softact.errors import InputError
from softact.hands import QuasiStaticSpineHand
from softact.hands.spine import SpineHandConfig
from softact.study.contact import (
    LOAD_AXIAL_TORQUE,
    LOAD_CARRIED,
    LOAD_NONE,
    ContactConfig,
    FingertipContacts,
    TaskScene,
    fingertip_contacts,
    pad_hand,
    task_scene,
)
from softact.study.hold import evaluate_grasp, wrench_margin
from softact.synth.objects import make_object

DEMOS = Path(__file__).resolve().parents[2] / "demos"
WEIGHT = np.array([0.0, 0.0, 0.05 * 9.81, 0.0, 0.0, 0.0])  # hold a 50 g object against gravity


def test_antipodal_pinch_holds_with_the_analytic_margin() -> None:
    """Two opposed 1 N pads on a sphere lift 2 μ N: margin 1.2 / 0.49 (within the inscribed pyramid)."""
    p = np.array([[0.02, 0, 0], [-0.02, 0, 0]])
    s = wrench_margin(p, p / 0.02, np.array([1.0, 1.0]), np.zeros(3), WEIGHT, friction=0.6, edges=8)
    exact = 2 * 0.6 * 1.0 / WEIGHT[2]
    assert np.cos(np.pi / 8) * exact - 1e-9 <= s <= exact + 1e-9
    assert s > 1


def test_one_finger_zero_friction_and_one_sided_pads_fail() -> None:
    """One side pad, zero friction, or pads all on top cannot hold; three around the equator can."""
    p = np.array([[0.02, 0, 0], [-0.02, 0, 0]])
    assert wrench_margin(p[:1], p[:1] / 0.02, np.array([5.0]), np.zeros(3), WEIGHT, friction=0.6) == pytest.approx(0.0, abs=1e-9)
    assert wrench_margin(p, p / 0.02, np.array([5.0, 5.0]), np.zeros(3), WEIGHT, friction=0.0) == pytest.approx(0.0, abs=1e-9)
    ang = np.deg2rad([0, 120, 240])
    top = 0.02 * np.stack([0.5 * np.cos(ang), 0.5 * np.sin(ang), np.full(3, np.sqrt(0.75))], axis=1)  # 60° above the equator
    assert wrench_margin(top, top / 0.02, np.full(3, 5.0), np.zeros(3), WEIGHT, friction=0.6) == pytest.approx(0.0, abs=1e-9)
    ring = 0.02 * np.stack([np.cos(ang), np.sin(ang), np.zeros(3)], axis=1)
    s = wrench_margin(ring, ring / 0.02, np.full(3, 0.5), np.zeros(3), WEIGHT, friction=0.6)
    assert np.cos(np.pi / 8) * 3 * 0.6 * 0.5 / WEIGHT[2] - 1e-9 <= s <= 3 * 0.6 * 0.5 / WEIGHT[2] + 1e-9
    # Nothing to balance → the cap; a torque-only row that the pads cannot produce → 0.
    assert wrench_margin(p, p / 0.02, np.ones(2), np.zeros(3), np.zeros(6), friction=0.6, cap=7.0) == 7.0
    twist = np.array([0, 0, 0, 0, 0, 0.01])
    rows = np.array([[0, 0, 0, 0, 0, 1.0]])
    assert wrench_margin(p, p / 0.02, np.ones(2), np.zeros(3), twist, friction=0.0, rows=rows) == pytest.approx(0.0, abs=1e-9)
    # With friction: each pad gives μ N of tangential force at 20 mm: 2 × 0.6 × 1 × 0.02 = 0.024 N·m.
    s = wrench_margin(p, p / 0.02, np.ones(2), np.zeros(3), twist, friction=0.6, rows=rows)
    assert np.cos(np.pi / 8) * 2.4 - 1e-9 <= s <= 2.4 + 1e-9


def test_cartesian_compliance_matches_energy_minimisation() -> None:
    """n·(J K⁻¹ Jᵀ) n from the Jacobian equals the deflection of the spine under a small force (energy minimum)."""
    hand = QuasiStaticSpineHand()
    centre = pad_hand(hand, 0.008)
    rng = np.random.default_rng(3)
    tau = rng.uniform(-0.02, 0.02, size=(3, 14))
    k = hand.config.joint_stiffness
    c0, jac = centre.fingertip_positions_and_jacobian(tau)
    comp = k * jac[0] @ jac[0].T
    f = np.array([1e-3, -2e-3, 1.5e-3])  # N, small: linear regime

    def energy(theta: np.ndarray) -> float:
        act = tau.copy()
        act[0] = k * theta  # the spine's angle is τ / k
        c = centre.fingertip_positions(act)[0]
        return 0.5 * k * float(theta @ theta) - float(tau[0] @ theta) - float(f @ c)

    res = minimize(energy, tau[0] / k, method="BFGS", options={"gtol": 1e-12})
    act = tau.copy()
    act[0] = k * res.x
    moved = centre.fingertip_positions(act)[0] - c0[0]
    np.testing.assert_allclose(moved, comp @ f, rtol=0.05, atol=2e-7)


def _one_frame_scene(obj, position: np.ndarray) -> TaskScene:
    pose = np.concatenate([position, [1.0, 0, 0, 0]])[None]
    return TaskScene(task="test", obj=obj, fps=60.0, object_pose=pose, load=np.array([LOAD_CARRIED]),
                     wrench=WEIGHT[None], axis=np.array([[0, 0, 1.0]]), end_frame=0)


def test_straight_finger_pressing_along_its_axis() -> None:
    """A straight finger pushed 3 mm into a sphere along its axis: force = depth × pad stiffness (the spine is rigid axially)."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1, base_radius=0.0))
    cfg = ContactConfig(tip_radius=0.008, pad_stiffness=400.0)
    # Pad centre of the straight finger: 8 capsules × 10 mm up the EE z axis.
    centre = np.array([0.0, 0.0, 0.08])
    obj = make_object("sphere", radius=0.02, mass=0.05)
    scene = _one_frame_scene(obj, centre + np.array([0, 0, 0.02 + 0.008 - 0.003]))
    ee = np.array([[0, 0, 0, 1.0, 0, 0, 0]])
    c = fingertip_contacts(hand, np.zeros((1, 1, 14)), ee, scene, cfg)
    np.testing.assert_allclose(c.centre[0, 0], centre, atol=1e-12)
    assert c.active[0, 0] and c.depth[0, 0] == pytest.approx(0.003, abs=1e-9)
    np.testing.assert_allclose(c.normal[0, 0], [0, 0, -1], atol=1e-6)
    np.testing.assert_allclose(c.point[0, 0], centre + np.array([0, 0, 0.005]), atol=1e-6)  # the sphere's lowest point
    assert c.force[0, 0] == pytest.approx(0.003 * 400.0, rel=1e-6)
    # Away from the object: no contact, no force.
    far = fingertip_contacts(hand, np.zeros((1, 1, 14)), ee, _one_frame_scene(obj, centre + np.array([0, 0, 0.05])), cfg)
    assert not far.active[0, 0] and far.force[0, 0] == 0.0
    with pytest.raises(InputError, match="tip_radius"):
        pad_hand(hand, 0.02)


def _contacts(rel: np.ndarray, centre: np.ndarray, forces: np.ndarray) -> FingertipContacts:
    """Hand-made pad contacts at ``centre (T, 3) + rel (N_f, 3)`` with normals along ``rel``."""
    t, nf = forces.shape
    normal = np.broadcast_to(rel / np.linalg.norm(rel, axis=-1, keepdims=True), (t, nf, 3)).copy()
    points = centre[:, None] + rel[None]
    return FingertipContacts(centre=points, signed_distance=np.zeros((t, nf)), active=forces > 0, point=points, normal=normal,
                             depth=forces / 500.0, compliance=np.full((t, nf), 1 / 500.0), force=forces,
                             resolved_centre=np.zeros((t, nf, 3)), resolved_local=np.zeros((nf, 3)))


def test_drop_model_and_pose_tolerance() -> None:
    """A pinch that lets go for 5 frames mid-lift drops the object (pose test fails); a 2-frame slip is tolerated."""
    t = 40
    obj = make_object("sphere", radius=0.02, mass=0.05)
    pose = np.zeros((t, 7))
    pose[:, 3] = 1.0
    pose[:, 2] = obj.bottom + np.linspace(0, 0.1, t)  # a 10 cm lift
    load = np.full(t, LOAD_CARRIED)
    load[:5] = LOAD_NONE  # resting on the table first
    scene = TaskScene(task="test", obj=obj, fps=60.0, object_pose=pose, load=load, wrench=np.tile(WEIGHT, (t, 1)),
                      axis=np.tile([0, 0, 1.0], (t, 1)), end_frame=t - 1)
    rel = np.array([[0.02, 0, 0], [-0.02, 0, 0]])
    cfg = ContactConfig()
    ok = evaluate_grasp(_contacts(rel, pose[:, :3], np.ones((t, 2))), scene, cfg)
    assert ok["success"] and ok["drop_frame"] is None and ok["hold_fraction"] == 1.0 and ok["geometric_hold_fraction"] == 1.0
    assert ok["position_error"] == 0.0 and ok["angle_error_deg"] == 0.0 and ok["one_sided_fraction"] == 0.0
    forces = np.ones((t, 2))
    forces[20:25] = 0.0
    res = evaluate_grasp(_contacts(rel, pose[:, :3], forces), scene, cfg)
    assert res["drop_frame"] == 20 and not res["success"]
    assert res["position_error"] == pytest.approx(0.1, abs=1e-9)  # back on the table
    forces = np.ones((t, 2))
    forces[20:22] = 0.0
    short = evaluate_grasp(_contacts(rel, pose[:, :3], forces), scene, cfg)
    assert short["drop_frame"] is None and short["success"] and short["hold_fraction"] == pytest.approx(33 / 35)
    corner = evaluate_grasp(_contacts(np.array([[0, 0, 0.02], [0.02, 0, 0]]), pose[:, :3], np.ones((t, 2))), scene, cfg)
    assert corner["one_sided_fraction"] == 1.0 and not corner["success"]  # top + side pads: nothing opposes them
    # Zero friction: the same pinch never holds.
    slick = evaluate_grasp(_contacts(rel, pose[:, :3], np.ones((t, 2))), scene, ContactConfig(friction=0.0))
    assert not slick["success"] and slick["hold_fraction"] == 0.0 and slick["drop_frame"] == 5


def test_required_wrench_matches_the_demo_contact_forces() -> None:
    """While carried, the required hand force m(a − g) equals the demo's net contact force on the object."""
    demo = load_demo(DEMOS / "tripod_pinch_sphere.npz")
    scene = task_scene(demo)
    frames = np.flatnonzero(scene.load == LOAD_CARRIED)
    assert frames.size > 30
    weight = scene.obj.mass * 9.81
    force_err, torque_err = [], []
    for t in frames:
        pts, f = demo.contacts_at(int(t))
        force_err.append(np.linalg.norm(-f.sum(axis=0) - scene.wrench[t, :3]))
        torque_err.append(np.linalg.norm(-np.cross(pts - scene.object_pose[t, :3], f).sum(axis=0) - scene.wrench[t, 3:]))
    # Finite differences of the pose agree with the generator's analytic accelerations, except
    # within a frame of a phase boundary (the min-jerk jerk is discontinuous there).
    assert np.median(force_err) < 0.005 * weight and np.max(force_err) < 0.06 * weight
    assert np.median(torque_err) < 0.005 * weight * 0.02 and np.max(torque_err) < 0.06 * weight * 0.02
    bulb = task_scene(load_demo(DEMOS / "bulb_twist.npz"))
    assert np.count_nonzero(bulb.load == LOAD_AXIAL_TORQUE) > 20
    twist = np.flatnonzero(bulb.load == LOAD_AXIAL_TORQUE)
    # The socket's resisting torque dominates the axial requirement (0.02 N·m).
    assert np.median(bulb.wrench[twist, 5]) == pytest.approx(0.02, rel=0.2)
    assert bulb.end_frame == demo.num_frames - 1 or bulb.end_frame > twist.max()
