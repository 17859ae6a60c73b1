"""Newton (Featherstone) backend against the NumPy simulator on the same grasp (slow: Warp kernels)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from softact.rigid.grasp.controller import BlendedController, ControllerGains, digit_motor_map
from softact.rigid.grasp.hand import DIGIT_OF_JOINT, ThreeDigitHand
from softact.rigid.grasp.objects import get_object
from softact.rigid.grasp.scene import nominal_pose, object_start
from softact.rigid.grasp.sensing import contact_signature
from softact.rigid.grasp.sim import PenaltyGraspSim, TeacherInput

pytestmark = pytest.mark.slow


def _hold(sim, steps: int, push: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    hand = sim.hand
    obj = get_object("box")
    squeeze, touch = nominal_pose(hand, obj, 0.01)
    obs = sim.reset(obj, touch, object_start(obj), np.random.default_rng(0))
    ctl = BlendedController(ControllerGains(), digit_motor_map(DIGIT_OF_JOINT, 3), sim.control_dt)
    for _ in range(steps):
        obs = sim.step(ctl(squeeze, np.zeros(3), obs.theta, np.zeros(3), 0.0), None if push is None else TeacherInput(object_force=push))
    s, _ = contact_signature(obs.taxels, sim.normals)
    return obs.theta, s, obs.object_pos


def test_newton_matches_numpy_sim_on_position_grasp() -> None:
    """After 0.6 s of squeezing both backends agree on pose (< 1°), pressures (< 20 %) and x, y of the box (< 3 mm).

    The vertical drift differs (Newton's regularised friction vs the NumPy stick spring), so z is
    only checked to 1 cm.
    """
    os.environ.setdefault("WARP_CACHE_PATH", os.path.join(os.path.dirname(__file__), "..", "..", "..", ".warp_cache"))
    from softact.rigid.grasp.newton_sim import NewtonGraspSim

    hand = ThreeDigitHand()
    th_n, s_n, x_n = _hold(NewtonGraspSim(hand=hand), 60)
    th_p, s_p, x_p = _hold(PenaltyGraspSim(hand=hand), 60)
    np.testing.assert_allclose(np.rad2deg(th_n), np.rad2deg(th_p), atol=1.0)
    np.testing.assert_allclose(s_n, s_p, rtol=0.2)
    assert np.all(s_n > 3.0)
    np.testing.assert_allclose(x_n[:2], x_p[:2], atol=3e-3)
    assert abs(x_n[2] - x_p[2]) < 1e-2


def test_newton_object_force_moves_object_along_force() -> None:
    """A +y force on the held object moves it toward +y (the free joint's force ordering is linear first)."""
    from softact.rigid.grasp.newton_sim import NewtonGraspSim

    _, _, x = _hold(NewtonGraspSim(), 40, push=np.array([0.0, 0.4, 0.0]))
    assert x[1] > 1e-3
