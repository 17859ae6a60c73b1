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
    """The soft body shrinks the bend; bends go the commanded way, grow with torque; rest is straight."""
    cfg = HandSimConfig(num_fingers=1, gravity=(0.0, 0.0, 0.0), finger=FingerConfig(cell=0.008))
    hand = SimSoftHand(cfg, device="cpu", settle_tol=1e-6)
    qs = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1))
    tau = np.zeros((4, 1, 14))
    tau[1, 0, 0::2] = 0.005
    tau[2, 0, 0::2] = 0.01
    tau[3, 0, 1::2] = 0.01
    tips = hand.fingertip_positions(tau)
    disp = tips[:, 0] - tips[0, 0]
    frame = hand.finger_frames[0]  # columns: x flexion axis, y radial, z finger axis
    local = disp @ frame
    # +τx curls toward the hand axis (−y local), +τy bends toward +x local; magnitude grows with torque.
    assert local[1, 1] < -1e-3 and local[2, 1] < 1.5 * local[1, 1]
    assert local[3, 0] > 5e-3 and abs(local[3, 1]) < 0.1 * local[3, 0]
    bend_qs = np.linalg.norm(qs.fingertip_positions(tau[2]) - qs.fingertip_positions(tau[0]))
    # 0.802 measured by validate-sim finger for this mesh (docs/simulation.md); 2.5x stiffer would be 0.6.
    assert 0.77 < np.linalg.norm(disp[2]) / bend_qs < 0.83
    np.testing.assert_allclose(tips[0], qs.fingertip_positions(tau[0]), atol=2e-4)


def test_warm_start_matches_cold_start(rng) -> None:
    """A warm-started query settles faster and agrees with a cold start within the settling tolerance."""
    finger = FingerConfig(soft_body=False, num_capsules=4, length=0.05)
    cfg = HandSimConfig(num_fingers=1, gravity=(0.0, 0.0, 0.0), finger=finger)
    warm = SimSoftHand(cfg, device="cpu", settle_tol=1e-6)
    cold = SimSoftHand(cfg, device="cpu", settle_tol=1e-6, warm_start=False)
    tau = rng.uniform(-0.03, 0.03, size=(2, 1, 6))
    warm.fingertip_positions(tau)
    tau2 = tau + 0.002
    np.testing.assert_allclose(warm.fingertip_positions(tau2), cold.fingertip_positions(tau2), atol=2e-5)
    assert warm.last_settle_times[-1] < cold.last_settle_times[-1]
