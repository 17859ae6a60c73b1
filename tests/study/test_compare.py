"""The retargeting-method comparison and the learned baseline."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from softact.cli import main
from softact.demo import save_demo
from softact.errors import InputError
from softact.hands import QuasiStaticSpineHand, SpineHandConfig
from softact.retarget import RetargetConfig
from softact.retarget.pipeline import tracking_hand
from softact.study.compare import CompareConfig, perturbed_hand, replay_metrics
from softact.study.learned import KeypointRegressor
from softact.study.methods import METHODS, method_config, run_method
from tests.meshes import tiny_demo


def test_regressor_inverts_the_hand_on_its_training_distribution() -> None:
    """A fitted inverse's actuation reaches held-out profile fingertips and the rest fingertips to a few mm."""
    hand = QuasiStaticSpineHand()
    reg = KeypointRegressor(samples=20000, random_state=0).fit(hand)
    rng = np.random.default_rng(5)
    lo, hi = hand.actuation_limits()
    tau = reg.sample_actuations(lo[0], hi[0], 200, rng)
    tips = hand.fingertip_positions(np.repeat(tau[:, None], 3, axis=1))
    reached = hand.fingertip_positions(reg.predict(tips))
    err = np.linalg.norm(reached - tips, axis=-1)
    assert np.sqrt(np.mean(err**2)) < 0.004
    assert reg.train_error_ < 0.004 < 0.1 * reg.tip_spread_
    rest_tips = hand.fingertip_positions(hand.rest_actuation())
    assert np.linalg.norm(hand.fingertip_positions(reg.predict(rest_tips)) - rest_tips, axis=-1).max() < 0.004


def test_regressor_lookup_is_the_brute_force_nearest_fingertip() -> None:
    """predict returns the actuation of the training fingertip nearest the target (brute force over all kept samples)."""
    hand = QuasiStaticSpineHand()
    reg = KeypointRegressor(samples=2000, random_state=1).fit(hand)
    frames, base = reg._frames(hand), hand.base_positions
    stored = hand.fingertip_positions(np.repeat(reg.actuations_[:, None], 3, axis=1))  # (n, 3, 3)
    targets = hand.fingertip_positions(np.random.default_rng(2).uniform(-0.04, 0.04, size=(30, 3, 14)))
    got = reg.predict(targets)  # (30, 3, A)
    for f in range(3):
        local_stored = (stored[:, f] - base[f]) @ frames[f]
        local_target = (targets[:, f] - base[f]) @ frames[f]
        d = np.linalg.norm(local_target[:, None] - local_stored[None], axis=-1)
        np.testing.assert_allclose(got[:, f], reg.actuations_[d.argmin(axis=1)])


def test_regressor_trajectory_reaches_wound_fingers_without_jumping_branches() -> None:
    """With a study's 0.55 N·m limits (15 rad of curl) the whole range is sampled; a smooth curl-up is tracked smoothly."""
    hand = QuasiStaticSpineHand(SpineHandConfig(torque_limit=0.55))
    reg = KeypointRegressor(samples=100000, random_state=0).fit(hand)
    np.testing.assert_allclose(reg.sample_upper_, 0.55)
    np.testing.assert_allclose(reg.sample_lower_, -0.55)
    ramp = np.linspace(0.0, 1.0, 120)[:, None, None]
    tau = np.broadcast_to(ramp * np.tile([0.35, 0.1], 7), (120, 3, 14))  # curls to 7 × 0.35 / 0.2 ≈ 12 rad
    tips = hand.fingertip_positions(tau)
    smooth = reg.predict_trajectory(tips)
    err = np.linalg.norm(hand.fingertip_positions(smooth) - tips, axis=-1)
    assert np.sqrt(np.mean(err**2)) < 0.005
    plain = KeypointRegressor(samples=100000, smoothness=0.0, random_state=0).fit(hand).predict_trajectory(tips)
    jump, plain_jump = (np.percentile(np.abs(np.diff(a, axis=0)).max(axis=(1, 2)), 90) for a in (smooth, plain))
    assert jump < 0.5 * plain_jump  # the prior keeps consecutive frames on one winding (0.25 vs 0.84 N·m)
    with pytest.raises(InputError, match=r"tips: expected shape \(T, 3, 3\)"):
        reg.predict_trajectory(tips[0])


class _LongerSecondFinger(QuasiStaticSpineHand):
    """A spine hand whose second finger's tips sit 5 % farther from its base (not a rotated copy)."""

    def fingertip_positions(self, actuation: np.ndarray) -> np.ndarray:
        tips = super().fingertip_positions(actuation)
        base = self.base_positions
        tips[..., 1, :] = base[1] + 1.05 * (tips[..., 1, :] - base[1])
        return tips


def test_regressor_refuses_fingers_that_differ() -> None:
    """One regressor serves all fingers, so fitting it on a hand with a non-identical finger raises InputError."""
    with pytest.raises(InputError, match="identical up to rotation"):
        KeypointRegressor(samples=200, random_state=0).fit(_LongerSecondFinger())


def test_method_configs() -> None:
    """Every method maps onto the intended retarget settings."""
    base = RetargetConfig()
    assert method_config("softact_no_refine", base).stage2.refine is False
    assert method_config("softact_uniform", base).stage1.allocation == "uniform"
    assert method_config("softact_force", base).stage2.force_feedforward == 1.0
    assert method_config("softact", base).stage2.force_feedforward == 0.0
    assert method_config("kinematic", base).method == "kinematic"
    with pytest.raises(ValueError, match="method"):
        method_config("nope", base)


def test_replay_on_unperturbed_hand_reproduces_retarget() -> None:
    """With zero perturbation the replay of the tracked point (pad centre) equals the retargeter's achieved one."""
    demo = tiny_demo()
    hand = QuasiStaticSpineHand()
    res = run_method("softact", demo, hand, RetargetConfig())
    cfg = CompareConfig(stiffness_scale=0.0, length_scale=0.0, radius_scale=0.0)
    same = QuasiStaticSpineHand(perturbed_hand(RetargetConfig().hand, cfg, np.random.default_rng(0)))
    replayed = tracking_hand(same, RetargetConfig().stage2.pad_radius).fingertip_positions(res.actuation)
    np.testing.assert_allclose(replayed, res.fingertip_actual, atol=1e-12)
    m = replay_metrics(replayed, res.fingertip_target, res.fingertip_reference)
    assert m["tracking_rmse"] == pytest.approx(float(np.sqrt(np.mean(res.tracking_rmse**2))), rel=1e-9)


@pytest.mark.filterwarnings("ignore::sklearn.exceptions.ConvergenceWarning")
def test_compare_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`softact compare-retarget` writes a table with every method, metrics and a plot."""
    path = save_demo(tiny_demo(), tmp_path / "tiny.npz")
    out = tmp_path / "cmp"
    rc = main(["compare-retarget", str(path), "--out", str(out), "--set", "seeds=2",
               "--set", "regressor_samples=500", "--set", "regressor_neighbours=4"])
    assert rc == 0
    report = json.loads((out / "metrics.json").read_text())
    assert {r["method"] for r in report["rows"]} == set(METHODS)
    assert len(report["rows"]) == 2 * len(METHODS)
    assert all(np.isfinite(r["tracking_rmse"]) for r in report["rows"])
    text = (out / "results.md").read_text()
    for m in METHODS:
        assert f"| {m} |" in text
    assert (out / "tracking_rmse.png").stat().st_size > 5_000
    assert json.loads((out / "config.json").read_text())["seeds"] == 2
    assert "tracking RMSE" in capsys.readouterr().out
