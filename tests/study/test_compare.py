"""The retargeting-method comparison and the learned baseline."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from softact.cli import main
from softact.demo import save_demo
from softact.hands import QuasiStaticSpineHand, SpineHandConfig
from softact.retarget import RetargetConfig
from softact.retarget.pipeline import tracking_hand
from softact.study.compare import CompareConfig, perturbed_hand, replay_metrics
from softact.study.learned import KeypointRegressor
from softact.study.methods import METHODS, method_config, run_method
from tests.meshes import tiny_demo


def test_regressor_inverts_the_hand_on_its_training_distribution() -> None:
    """A fitted regressor's actuation reaches held-out profile fingertips to a few mm."""
    hand = QuasiStaticSpineHand()
    reg = KeypointRegressor(samples=3000, max_iter=200, random_state=0).fit(hand)
    rng = np.random.default_rng(5)
    lo, hi = hand.actuation_limits()
    tau = reg.sample_actuations(lo[0], hi[0], 200, rng)
    tips = hand.fingertip_positions(np.repeat(tau[:, None], 3, axis=1))
    reached = hand.fingertip_positions(reg.predict(tips))
    err = np.linalg.norm(reached - tips, axis=-1)
    assert np.sqrt(np.mean(err**2)) < 0.006
    assert reg.train_error_ < 0.006
    # Rest-pose fingertips need (almost) no torque.
    rest = reg.predict(hand.fingertip_positions(hand.rest_actuation())[None])[0]
    assert np.abs(rest).max() < 0.3 * hi.max()


def test_regressor_samples_postures_not_the_torque_limits() -> None:
    """With a study's 0.55 N·m limits the profiles stay in the posture range and the fit beats the mean by > 10×."""
    hand = QuasiStaticSpineHand(SpineHandConfig(torque_limit=0.55))
    reg = KeypointRegressor(samples=6000, max_iter=300, random_state=0).fit(hand)
    span = 0.2 * 2.5 / 7  # k · max_curl / J, N·m
    np.testing.assert_allclose(reg.sample_upper_, span)
    np.testing.assert_allclose(reg.sample_lower_, -span)
    assert reg.train_error_ < 0.1 * reg.tip_spread_
    # Over the whole limit range the inverse is a many-to-one tangle: no better than predicting the mean.
    wide = KeypointRegressor(samples=2000, max_iter=100, max_curl=None, random_state=0).fit(hand)
    assert wide.train_error_ > 0.5 * wide.tip_spread_


class _LongerSecondFinger(QuasiStaticSpineHand):
    """A spine hand whose second finger's tips sit 5 % farther from its base (not a rotated copy)."""

    def fingertip_positions(self, actuation: np.ndarray) -> np.ndarray:
        tips = super().fingertip_positions(actuation)
        base = self.base_positions
        tips[..., 1, :] = base[1] + 1.05 * (tips[..., 1, :] - base[1])
        return tips


def test_regressor_refuses_fingers_that_differ() -> None:
    """One regressor serves all fingers, so fitting it on a hand with a non-identical finger raises InputError."""
    from softact.errors import InputError

    with pytest.raises(InputError, match="identical up to rotation"):
        KeypointRegressor(samples=200, max_iter=5, random_state=0).fit(_LongerSecondFinger())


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
               "--set", "regressor_samples=500", "--set", "regressor_iterations=20"])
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
