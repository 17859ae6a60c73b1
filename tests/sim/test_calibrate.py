"""Planning-model calibration: the quasi-static joint stiffness fitted to the FEM finger."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from softact.config import load_config
from softact.errors import InputError
from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
from softact.retarget.config import RetargetConfig
from softact.sim.calibrate import AXES, fit_stiffness_to_tips, torque_patterns

_SPINE = {"soft_body": False, "num_capsules": 5, "length": 0.058}


def test_fit_recovers_known_stiffness_from_spine_tips() -> None:
    """Tips of a spine with 0.31 N·m/rad (plus 0.1 mm noise) give back 0.31 from a 0.2 N·m/rad model."""
    rng = np.random.default_rng(3)
    spine = SpineHandConfig(num_fingers=1, base_radius=0.0, torque_limit=1.0)
    tau = torque_patterns((0.03, 0.06, 0.09), spine.num_capsules - 1)
    truth = QuasiStaticSpineHand(dataclasses.replace(spine, joint_stiffness=0.31))
    tips = truth.fingertip_positions(tau) + rng.normal(scale=1e-4, size=(len(tau), 1, 3))
    assert fit_stiffness_to_tips(spine, tau, tips) == pytest.approx(0.31, rel=2e-3)


def test_torque_patterns_axes() -> None:
    """Each magnitude gives a flexion, a side and an equal-split pattern of the same torque norm per joint."""
    tau = torque_patterns((0.02, 0.05), 3)[:, 0]
    assert tau.shape == (2 * len(AXES), 6)
    np.testing.assert_allclose(tau[0], [0.02, 0, 0.02, 0, 0.02, 0])
    np.testing.assert_allclose(tau[4], [0, 0.05, 0, 0.05, 0, 0.05])
    per_joint = np.hypot(tau[:, 0::2], tau[:, 1::2])
    np.testing.assert_allclose(per_joint, np.repeat([0.02, 0.05], 3)[:, None] * np.ones(3))


def test_fit_rejects_bad_shapes_and_nan() -> None:
    """Mismatched tips or non-finite tips raise InputError naming the argument."""
    spine = SpineHandConfig(num_fingers=1, base_radius=0.0)
    tau = torque_patterns((0.02,), spine.num_capsules - 1)
    with pytest.raises(InputError, match="tips: expected shape"):
        fit_stiffness_to_tips(spine, tau, np.zeros((len(tau), 2, 3)))
    with pytest.raises(InputError, match="non-finite"):
        fit_stiffness_to_tips(spine, tau, np.full((len(tau), 1, 3), np.nan))
    with pytest.raises(InputError, match="tau: expected shape"):
        fit_stiffness_to_tips(spine, tau[:, :, :4], np.zeros((len(tau), 1, 3)))


def test_fit_joint_stiffness_rejects_past_half_turn() -> None:
    """Torques that would curl the bare spine past pi are refused before any simulation."""
    pytest.importorskip("newton")
    from softact.sim.calibrate import fit_joint_stiffness

    with pytest.raises(InputError, match="past half a turn"):
        fit_joint_stiffness(torques=(0.02, 0.2))
    with pytest.raises(InputError, match="magnitudes > 0"):
        fit_joint_stiffness(torques=(0.0,))


def test_bare_fem_spine_calibrates_to_its_springs(tmp_path, capsys) -> None:
    """Without a soft body the FEM spine's fitted stiffness is its joints' 0.2 N·m/rad; the YAML loads as a RetargetConfig."""
    pytest.importorskip("newton")
    from softact.cli import main

    cfg = tmp_path / "spine.yaml"
    cfg.write_text("num_fingers: 2\nfinger:\n" + "".join(f"  {k}: {str(v).lower()}\n" for k, v in _SPINE.items()))
    out = tmp_path / "hand.yaml"
    code = main(["validate-sim", "stiffness", "--config", str(cfg), "--torques", "0.03", "0.06", "--device", "cpu",
                 "--out", str(out), "--json"])
    assert code == 0
    fit = json.loads(capsys.readouterr().out)
    assert fit["effective_stiffness"] == pytest.approx(0.2, rel=1e-3)
    assert all(s == pytest.approx(0.2, rel=1e-3) for s in fit["secant_stiffness"])
    assert fit["rms_error_fitted"] < 1e-5
    hand = load_config(RetargetConfig, out).hand
    assert (hand.num_fingers, hand.num_capsules) == (2, 5)
    assert hand.joint_stiffness == pytest.approx(fit["effective_stiffness"], rel=1e-5)
    assert json.loads(out.with_suffix(".json").read_text())["fit"]["torques"] == [0.03, 0.06]


@pytest.mark.slow
def test_soft_body_stiffens_the_finger_as_the_bend_check_says() -> None:
    """With the soft body (8 mm cells) k_eff ≈ k / bend ratio of validate-sim finger (0.802 → 0.249) and the fit cuts the tip error."""
    pytest.importorskip("newton")
    from softact.sim.calibrate import fit_joint_stiffness
    from softact.sim.config import FingerConfig

    fit = fit_joint_stiffness(FingerConfig(cell=0.008), device="cpu")
    assert 0.24 < fit.effective_stiffness < 0.26
    assert max(fit.secant_stiffness) - min(fit.secant_stiffness) < 0.01  # linear over the default torques
    assert fit.rms_error_fitted < 0.15 * fit.rms_error_physical
