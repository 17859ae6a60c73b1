"""Newton backend (SolverSteel with soft pads): static friction, sensed force, object loads; slow cross-checks."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.dirname(__file__), "..", "..", "..", ".warp_cache"))

from softact.rigid.grasp.controller import BlendedController, ControllerGains
from softact.rigid.grasp.hand import ThreeDigitHand, force_motor_map
from softact.rigid.grasp.hold import hold_trial
from softact.rigid.grasp.newton_sim import NewtonSimConfig, tip_contact_forces
from softact.rigid.grasp.objects import get_object
from softact.rigid.grasp.scene import nominal_pose, object_start
from softact.rigid.grasp.sensing import contact_signature
from softact.rigid.grasp.sim import PenaltyGraspSim, SimConfig, TeacherInput

NO_GRAVITY = (0.0, 0.0, 0.0)


def _newton(**sim_kw):
    from softact.sim.warp_setup import init_warp

    init_warp()
    from softact.rigid.grasp.newton_sim import NewtonGraspSim

    solver_kw = {k: sim_kw.pop(k) for k in list(sim_kw) if k in ("solver", "dt", "compliant_pads")}
    return NewtonGraspSim(SimConfig(**sim_kw), newton_config=NewtonSimConfig(**solver_kw))


def _squeeze(sim, steps: int, obj_name: str = "box", push: np.ndarray | None = None):
    obj = get_object(obj_name)
    squeeze, touch = nominal_pose(sim.hand, obj, 0.01)
    obs = sim.reset(obj, touch, object_start(obj), np.random.default_rng(0))
    ctl = BlendedController(ControllerGains(), force_motor_map(), sim.control_dt)
    for _ in range(steps):
        obs = sim.step(ctl(squeeze, np.zeros(3), obs.theta, np.zeros(3), 0.0), None if push is None else TeacherInput(object_force=push))
    return obs


def test_tip_contact_forces_sign_conventions() -> None:
    """Compressive normal force and tip→object direction come out the same whichever shape the tip is."""
    n = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    # Contact 0: tip (shape 5) is shape 0 and the object (shape 9) lies along +x; the force on the
    # tip's body is −2 N x. Contact 1: the object is shape 0 below the tip (shape 6), normal +z; the
    # force on the object's body is −3 N z.
    f = np.array([[-2.0, 0.5, 0.0], [0.0, 0.2, -3.0]])
    fn, d = tip_contact_forces(2, np.array([5, 9]), np.array([9, 6]), n, f, (5, 6, 7), 9)
    np.testing.assert_allclose(fn, [2.0, 3.0, 0.0])
    np.testing.assert_allclose(d[0], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(d[1], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(d[2], [1.0, 0.0, 0.0])  # no contact: default direction


def test_steel_static_friction_holds_box_at_mu_1_and_not_at_mu_0() -> None:
    """Under its weight plus a ±0.3 N sweep the squeezed box stays put (< 1 mm, no creep) with μ = 1 and falls out with μ = 0."""
    held = hold_trial(_newton(friction=1.0, gravity=NO_GRAVITY), get_object("box"), settle=0.6, hold=1.0)
    assert held.held and abs(held.sag) < 1e-3 and abs(held.creep_rate) < 5e-4 and min(held.s_loaded) > 5.0
    slipped = hold_trial(_newton(friction=0.0, gravity=NO_GRAVITY), get_object("box"), settle=0.6, hold=1.0)
    assert not slipped.held and slipped.dropped and slipped.sag > 0.04


def test_pad_spring_force_equals_solver_contact_force() -> None:
    """The force the taxels read (pad spring k·δ along the normal) matches Steel's contact impulse / dt (CONTACT_F) within 5 %."""
    sim = _newton(gravity=NO_GRAVITY)
    _squeeze(sim, 60)
    ct = sim.contacts
    n = int(ct.rigid_contact_count.numpy()[0])
    fn_solver, _ = tip_contact_forces(n, ct.rigid_contact_shape0.numpy(), ct.rigid_contact_shape1.numpy(), ct.rigid_contact_normal.numpy(),
                                      sim.observables.contact_f.numpy()[:n, :3], sim._tip_shapes, sim._obj_shape)
    assert np.all(sim.fn > 0.3)
    np.testing.assert_allclose(sim.fn, fn_solver, rtol=0.05)


@pytest.mark.slow
def test_newton_object_force_moves_object_along_force() -> None:
    """A ±y force on the held box moves it along the force (the free joint's force is linear first, world frame)."""
    sim = _newton(gravity=NO_GRAVITY)
    dy = [(_squeeze(sim, 40, push=np.array([0.0, f, 0.0])).object_pos[1]) for f in (0.4, -0.4)]
    assert dy[0] > 5e-5 and dy[1] < -5e-5


@pytest.mark.slow
def test_newton_matches_numpy_sim_on_position_grasp() -> None:
    """After 0.6 s of squeezing the box both backends agree on pose (< 1.5°), pressures (< 25 %) and box x, y (< 3 mm)."""
    hand = ThreeDigitHand()
    obs_n = _squeeze(_newton(), 60)
    sim_p = PenaltyGraspSim(hand=hand)
    obs_p = _squeeze(sim_p, 60)
    s_n = contact_signature(obs_n.taxels, sim_p.normals)[0]
    s_p = contact_signature(obs_p.taxels, sim_p.normals)[0]
    np.testing.assert_allclose(np.rad2deg(obs_n.theta), np.rad2deg(obs_p.theta), atol=1.5)
    np.testing.assert_allclose(s_n, s_p, rtol=0.25)
    np.testing.assert_allclose(obs_n.object_pos[:2], obs_p.object_pos[:2], atol=3e-3)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["featherstone", "xpbd"])
def test_solvers_without_static_friction_lose_the_can(solver: str) -> None:
    """Featherstone (viscous penalty friction) and XPBD let the small can slide out at μ = 1, where Steel holds it (documents the solver choice)."""
    assert hold_trial(_newton(friction=1.0, gravity=NO_GRAVITY), get_object("small_can")).held
    assert not hold_trial(_newton(friction=1.0, gravity=NO_GRAVITY, solver=solver, dt=0.002), get_object("small_can")).held


@pytest.mark.slow
def test_learning_loop_on_newton_keeps_the_can_under_gravity() -> None:
    """A short demonstration and one refinement round on Newton with gravity: every phase holds the can and Ω1 evaluates in range."""
    from softact.rigid.grasp.learning import GraspLab, LearningConfig

    lab = GraspLab(get_object("small_can"), LearningConfig(demo_duration=1.0, correction_duration=1.5, eval_duration=1.5, pre_grasp_duration=0.5, k_max=2), seed=0)
    assert type(lab.sim).__name__ == "NewtonGraspSim"
    demo = lab.demonstrate()
    assert not demo.dropped.any() and demo.in_contact.all(axis=1).mean() > 0.9
    _, m1 = lab.refine(lab.fit(demo))
    metrics = lab.evaluate(m1)
    assert metrics["dropped"] == 0.0 and metrics["time_in_fc"] > 80.0
