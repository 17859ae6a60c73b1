"""Quasi-static spine hand: kinematics and Jacobian."""

from __future__ import annotations

import numpy as np
import pytest

from softact.hands import QuasiStaticSpineHand, SoftHandModel, SpineHandConfig
from softact.errors import ConfigError


def test_protocol_and_rest_pose() -> None:
    """The model satisfies SoftHandModel; straight fingers end 8 capsules + tip offset above their bases."""
    hand = QuasiStaticSpineHand()
    assert isinstance(hand, SoftHandModel)
    tips = hand.fingertip_positions(hand.rest_actuation())
    np.testing.assert_allclose(tips[:, :2], hand.base_positions[:, :2], atol=1e-15)
    np.testing.assert_allclose(tips[:, 2], 8 * 0.010 + 0.008, atol=1e-15)


def test_jacobian_matches_finite_differences(rng: np.random.Generator) -> None:
    """The analytic Jacobian equals central differences at random actuations."""
    hand = QuasiStaticSpineHand(SpineHandConfig(num_fingers=4))
    lo, hi = hand.actuation_limits()
    tau = rng.uniform(lo, hi)
    jac = hand.fingertip_jacobian(tau)
    eps = 1e-7
    num = np.zeros_like(jac)
    for a in range(hand.actuation_dim):
        d = np.zeros_like(tau)
        d[:, a] = eps
        num[:, :, a] = (hand.fingertip_positions(tau + d) - hand.fingertip_positions(tau - d)) / (2 * eps)
    np.testing.assert_allclose(jac, num, atol=1e-7)


def test_uniform_bend_is_a_circular_arc() -> None:
    """Equal flexion torque θ=τ/k per joint gives the analytic chord of a polygonal arc, toward the axis."""
    cfg = SpineHandConfig(num_fingers=3, tip_offset=0.0)
    hand = QuasiStaticSpineHand(cfg)
    tau = np.zeros((3, hand.actuation_dim))
    tau[:, 0::2] = 0.02
    theta = 0.02 / cfg.joint_stiffness
    tips = hand.fingertip_positions(tau)
    # Joint 1 sits one capsule above the base; the 7 moving capsules turn by k·θ each.
    k = np.arange(1, 8)
    radial = -cfg.capsule_length * np.sum(np.sin(k * theta))
    height = cfg.capsule_length * (1 + np.sum(np.cos(k * theta)))
    r_tip = np.linalg.norm(tips[:, :2], axis=1)
    np.testing.assert_allclose(r_tip, cfg.base_radius + radial, atol=1e-12)
    np.testing.assert_allclose(tips[:, 2], height, atol=1e-12)
    assert np.all(r_tip < cfg.base_radius)


def test_bad_inputs() -> None:
    """Wrong actuation shapes and invalid configs raise errors naming the field."""
    hand = QuasiStaticSpineHand()
    with pytest.raises(ValueError, match=r"actuation: expected shape \(\.\.\., 3, 14\)"):
        hand.fingertip_positions(np.zeros((3, 5)))
    with pytest.raises(ConfigError, match="torque_limit"):
        SpineHandConfig(torque_limit=0.0)


@pytest.mark.parametrize("field", ["base_radius", "capsule_length", "tip_offset"])
def test_lengths_given_in_mm_are_refused(field: str) -> None:
    """A hand length above half a metre (mm given for m) is refused, naming the field and the unit."""
    with pytest.raises(ConfigError, match=rf"{field}.*<= 0.5 m .*mm given\?"):
        SpineHandConfig(**{field: 10.0})
    SpineHandConfig(**{field: 0.5})
