"""SimSoftHand: the SoftHandModel interface backed by the simulator."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("newton")

from softact.hands import SoftHandModel  # noqa: E402
from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig  # noqa: E402
from softact.sim.config import FingerConfig, HandSimConfig  # noqa: E402
from softact.sim.hand_model import SimSoftHand  # noqa: E402


def test_bare_spine_jacobian_matches_analytic(rng) -> None:
    """With no soft body, the batched finite-difference Jacobian matches the analytic spine Jacobian."""
    finger = FingerConfig(soft_body=False, num_capsules=4, length=0.05)
    cfg = HandSimConfig(num_fingers=1, gravity=(0.0, 0.0, 0.0), finger=finger)
    hand = SimSoftHand(cfg, device="cpu", settle_tol=1e-6)
    assert isinstance(hand, SoftHandModel)
    tau = rng.uniform(-0.03, 0.03, size=(1, 6))
    tips, jac = hand.fingertip_positions_and_jacobian(tau)
    qs = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1, num_capsules=4))
    qtips, qjac = qs.fingertip_positions_and_jacobian(tau)
    np.testing.assert_allclose(tips, qtips, atol=5e-5)
    assert np.abs(jac - qjac).max() < 0.05 * np.abs(qjac).max()


def test_soft_body_reduces_bend() -> None:
    """The soft body shrinks the bend for the same torque; the bend goes the commanded way; rest is straight."""
    cfg = HandSimConfig(num_fingers=1, gravity=(0.0, 0.0, 0.0), finger=FingerConfig(cell=0.008))
    hand = SimSoftHand(cfg, device="cpu", settle_tol=1e-6)
    qs = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1))
    tau = np.zeros((1, 14))
    tau[0, 0::2] = 0.01
    tips = hand.fingertip_positions(np.stack([np.zeros_like(tau), tau]))
    bend_sim = np.linalg.norm(tips[1] - tips[0])
    bend_qs = np.linalg.norm(qs.fingertip_positions(tau) - qs.fingertip_positions(0 * tau))
    assert 0.3 < bend_sim / bend_qs < 0.98
    assert tips[1, 0, 0] < tips[0, 0, 0] - 1e-3  # +τx curls finger 0 (at +x) toward the hand axis
    np.testing.assert_allclose(tips[0], qs.fingertip_positions(0 * tau), atol=2e-4)
