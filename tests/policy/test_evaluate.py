"""Closed-loop evaluation: plant, observations, metrics, success, baselines and the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from softact.cli import main
from softact.demo import save_demo
from softact.policy.data import episode_observations, load_episode, resolve_features
from softact.policy.evaluate import (
    EvalConfig, PolicyController, QuasiStaticPlant, ReplayController, evaluate, hold_phase, rollout,
)
from softact.policy.train import build_policy
from tests.meshes import tiny_demo

from .helpers import TINY_POLICY, episodes, small_hand, tiny_run, write_episodes


class _Recorder(ReplayController):
    def __init__(self) -> None:
        super().__init__("replay")
        self.obs: list[np.ndarray] = []

    def act(self, t: int, obs: np.ndarray) -> np.ndarray:
        self.obs.append(obs.copy())
        return super().act(t, obs)


def test_replay_reproduces_retargeted_fingertips_and_training_observations() -> None:
    """Noise-free replay reaches fingertip_actual exactly, sees the training observations, and succeeds."""
    eps = episodes(2)
    layout = resolve_features(("actuation", "fingertip_actual", "ee_pose", "object_pose"), eps)
    ctrl = _Recorder()
    rolls = rollout(ctrl, QuasiStaticPlant(small_hand()), eps, layout, [0, 1], init_noise=0.0)
    for i, (r, ep) in enumerate(zip(rolls, eps)):
        np.testing.assert_allclose(r.fingertips, ep.fingertip_actual, atol=1e-12)
        seen = np.stack([o[i] for o in ctrl.obs])
        np.testing.assert_allclose(seen, episode_observations(ep, layout), atol=1e-12)
        m = r.metrics(EvalConfig())
        assert m["success"] and m["on_target_fraction"] == 1.0
        err = np.linalg.norm(ep.fingertip_actual - ep.fingertip_target, axis=-1)
        assert m["rmse_target"] == pytest.approx(float(np.sqrt(np.mean(err**2))))


def test_offset_commands_fail_the_success_criterion() -> None:
    """A controller that stays at rest while the reference grasps is scored as a failure with larger RMSE."""
    eps = episodes(1)
    layout = resolve_features(("actuation",), eps)
    rest = ReplayController("rest", lambda ep: np.zeros_like(ep.actuation))
    _, bad = evaluate(rest, QuasiStaticPlant(small_hand()), eps, layout, EvalConfig(episodes=1, init_noise=0.0))
    _, good = evaluate(ReplayController(), QuasiStaticPlant(small_hand()), eps, layout, EvalConfig(episodes=1, init_noise=0.0))
    assert not bad["per_episode"][0]["success"] and good["per_episode"][0]["success"]
    assert bad["summary"]["rmse_reference_mean"] > 2 * good["summary"]["rmse_reference_mean"]


def test_policy_rollouts_replan_every_ta_frames() -> None:
    """The policy controller runs batched receding-horizon rollouts: ceil(T / Ta) predictions each."""
    policy, _ = build_policy(tiny_run(), episodes(2), {})
    calls = []
    orig = policy.predict_action_chunk
    policy.predict_action_chunk = lambda obs, **kw: calls.append(obs.shape[0]) or orig(obs, **kw)  # type: ignore[method-assign]
    eps = episodes(2, frames=10)
    rolls, metrics = evaluate(PolicyController(policy), QuasiStaticPlant(small_hand()), eps, policy.obs_layout, EvalConfig(episodes=3))
    assert calls == [3, 3, 3]  # 10 frames, Ta = 4, one batch of 3 rollouts
    assert [r.fingertips.shape for r in rolls] == [(10, 2, 3)] * 3
    # The metrics, recomputed from the returned rollouts (synthetic episodes: every finger loaded, no
    # demo so the hold phase is the whole episode).
    cfg = EvalConfig(episodes=3)
    rmse_ref = [float(np.sqrt(np.mean(np.sum((r.fingertips - r.episode.fingertip_reference) ** 2, axis=-1)))) for r in rolls]
    rmse_tgt = [float(np.sqrt(np.mean(np.sum((r.fingertips - r.episode.fingertip_target) ** 2, axis=-1)))) for r in rolls]
    on_target = []
    for r in rolls:
        slack = (np.linalg.norm(r.fingertips - r.episode.fingertip_target, axis=-1)
                 - np.linalg.norm(r.episode.fingertip_actual - r.episode.fingertip_target, axis=-1))
        on_target.append(float(np.mean([all(row <= cfg.success_tolerance) for row in slack])))
    import statistics

    s = metrics["summary"]
    assert s["rollouts"] == 3 and [m["seed"] for m in metrics["per_episode"]] == [0, 1, 2]
    assert [m["loaded_fingers"] for m in metrics["per_episode"]] == [[0, 1]] * 3
    assert [m["rmse_reference"] for m in metrics["per_episode"]] == pytest.approx(rmse_ref, rel=1e-12)
    assert s["rmse_reference_mean"] == pytest.approx(statistics.mean(rmse_ref), rel=1e-12)
    assert s["rmse_reference_var"] == pytest.approx(statistics.variance(rmse_ref), rel=1e-9)
    assert s["rmse_reference_std"] == pytest.approx(statistics.stdev(rmse_ref), rel=1e-9)
    assert s["rmse_target_mean"] == pytest.approx(statistics.mean(rmse_tgt), rel=1e-12)
    assert s["rmse_target_var"] == pytest.approx(statistics.variance(rmse_tgt), rel=1e-9)
    assert s["on_target_fraction_mean"] == pytest.approx(statistics.mean(on_target), rel=1e-12)
    assert s["success_rate"] == pytest.approx(statistics.mean([f >= cfg.success_fraction for f in on_target]))
    assert s["rmse_reference_var"] > 0  # three rollouts with different seeds differ


@pytest.mark.parametrize("fast", [False, True])
def test_policy_rollout_does_not_depend_on_its_batch(fast: bool) -> None:
    """A rollout's executed actions are the same alone (seed 1) as in row 2 of a 2-rollout batch (seeds 0, 1)."""
    import torch

    torch.manual_seed(0)
    policy, _ = build_policy(tiny_run(), episodes(2), {})
    if fast:
        policy.set_sampler("ddpm", fast=True)
    eps = episodes(2, seed=3, frames=10)
    plant = QuasiStaticPlant(small_hand())
    alone, _ = evaluate(PolicyController(policy), plant, eps[1:], policy.obs_layout, EvalConfig(episodes=1, seed=1))
    batch, _ = evaluate(PolicyController(policy), plant, eps, policy.obs_layout, EvalConfig(episodes=2, seed=0))
    assert alone[0].seed == batch[1].seed == 1 and alone[0].episode is batch[1].episode
    np.testing.assert_allclose(batch[1].actuation, alone[0].actuation, rtol=0, atol=1e-7)
    np.testing.assert_allclose(batch[1].fingertips, alone[0].fingertips, rtol=0, atol=1e-7)  # float32 rounding of batched convolutions
    # Other seeds give other actions (the comparison above is not trivially true).
    other, _ = evaluate(PolicyController(policy), plant, eps[1:], policy.obs_layout, EvalConfig(episodes=1, seed=0))
    assert np.abs(other[0].actuation - alone[0].actuation).max() > 1e-4


@pytest.mark.parametrize("fast", [False, True])
def test_eval_config_sampler_override_is_applied(fast: bool) -> None:
    """EvalConfig(sampler='ddim', inference_steps=3) makes evaluate() sample DDIM-3 (3 UNet calls per plan), fast path kept."""
    import torch

    policy, _ = build_policy(tiny_run(), episodes(2), {})
    if fast:
        policy.set_sampler("ddpm", fast=True)
    assert policy.model.sampler_spec == ("ddpm", TINY_POLICY.num_train_timesteps)
    calls: list[int] = []
    handle = policy.model.unet.register_forward_hook(lambda *a: calls.append(1))
    eps = episodes(2, frames=10)
    evaluate(PolicyController(policy), QuasiStaticPlant(small_hand()), eps, policy.obs_layout,
             EvalConfig(episodes=1, sampler="ddim", inference_steps=3))
    handle.remove()
    assert policy.model.sampler_spec == ("ddim", 3) and bool(policy.model._fast) == fast
    if fast:  # the fused sampler's denoiser is not the UNet's forward: count its calls in a second run
        fused = policy.model._fast[0]
        denoise = fused.denoise
        fused.denoise = lambda *a: calls.append(1) or denoise(*a)  # type: ignore[method-assign]
        evaluate(PolicyController(policy), QuasiStaticPlant(small_hand()), eps, policy.obs_layout,
                 EvalConfig(episodes=1, sampler="ddim", inference_steps=3))
        assert policy.model._fast[0] is fused  # already DDIM-3: not rebuilt
    assert len(calls) == 3 * 3  # 10 frames, Ta = 4: three plans of three DDIM steps
    # Only the steps: the checkpoint's sampler kind (DDPM) with 2 steps.
    evaluate(PolicyController(policy), QuasiStaticPlant(small_hand()), eps, policy.obs_layout, EvalConfig(episodes=1, inference_steps=2))
    assert policy.model.sampler_spec == ("ddpm", 2)
    assert isinstance(policy.model.sampler.timesteps, torch.Tensor)


def test_frame_observations_reject_unknown_or_misfit_features() -> None:
    """An unknown feature name or a width other than the layout's raises, as episode_observations does."""
    from softact.errors import InputError
    from softact.policy.evaluate import frame_observations

    ep = episodes(1)[0]
    layout = resolve_features(("actuation", "ee_pose"), [ep])
    args = (ep.actuation[:1], ep.fingertip_actual[:1], ep.ee_pose[:1], None)
    np.testing.assert_allclose(frame_observations(layout, *args), episode_observations(ep, layout)[:1], atol=1e-12)
    for bad in ([*layout, ("joint_angles", 3)], [("actuation", 5), *layout[1:]]):
        with pytest.raises(InputError):
            episode_observations(ep, bad)
        with pytest.raises(InputError, match="joint_angles|expects 5"):
            frame_observations(bad, *args)


def test_sim_hand_config_is_gravity_free_with_the_spine_geometry() -> None:
    """--hand sim's FEM hand has no gravity (like the quasi-static training model) and the spine's geometry and limits."""
    from softact.hands.spine import SpineHandConfig
    from softact.policy.cli import sim_hand_config

    spine = SpineHandConfig(num_fingers=2, num_capsules=3, capsule_length=0.02, tip_offset=0.004, joint_stiffness=0.3)
    sim = sim_hand_config(spine)
    assert sim.gravity == (0.0, 0.0, 0.0)
    assert (sim.num_fingers, sim.base_radius) == (2, spine.base_radius)
    f = sim.finger
    assert (f.num_capsules, f.capsule_length, f.tip_offset, f.joint_stiffness, f.torque_limit) == (3, 0.02, 0.004, 0.3, spine.torque_limit)


@pytest.mark.slow
def test_sim_hand_rest_fingertips_match_the_quasi_static_hand() -> None:
    """The FEM hand of --hand sim (built from an episode's hand description) rests where the quasi-static spine does (< 1 µm)."""
    pytest.importorskip("warp")
    pytest.importorskip("newton")
    from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
    from softact.policy.cli import hand_from_description
    from softact.retarget.pipeline import hand_description

    qs = QuasiStaticSpineHand(SpineHandConfig())
    sim = hand_from_description(hand_description(qs), "sim")
    rest = np.zeros((1, qs.num_fingers, qs.actuation_dim))
    # With gravity along -z (the former setting) the fingertips sagged by 6.5 µm.
    np.testing.assert_allclose(sim.fingertip_positions(rest), qs.fingertip_positions(rest), rtol=0, atol=1e-6)


def test_hold_phase_from_demo_contacts(tmp_path: Path) -> None:
    """The hold phase spans the demo's first to last contact frame; without a demo, the whole episode."""
    demo = tiny_demo(frames=12)
    path = save_demo(demo, tmp_path / "d.npz")
    ep = episodes(1, frames=12)[0]
    assert hold_phase(ep)[1] == "whole episode"
    ep.demo = str(path)
    mask, source = hold_phase(ep)
    assert source == "demo contacts"
    assert mask.tolist() == [t >= demo.contact_frame.min() for t in range(12)]


def test_cli_train_then_eval_and_baselines(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """train-diffusion then eval (policy, replay, kinematic) write their outputs; bad input exits 2."""
    from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
    from softact.retarget import RetargetConfig, retarget

    demo_path = save_demo(tiny_demo(frames=12), tmp_path / "demo.npz")
    hand_cfg = SpineHandConfig(num_fingers=2, num_capsules=3, capsule_length=0.02)
    result = retarget(tiny_demo(frames=12), QuasiStaticSpineHand(hand_cfg), RetargetConfig(hand=hand_cfg), demo_path=str(demo_path))
    result.save(tmp_path / "data" / "tiny.retarget.npz")
    write_episodes(tmp_path / "data", episodes(2, frames=12))
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(
        "policy: {horizon: 8, n_obs_steps: 2, n_action_steps: 4, diffusion_step_embed_dim: 16, down_dims: [16, 32], "
        "n_groups: 4, kernel_size: 3, num_train_timesteps: 10, obs_features: [actuation, fingertip_actual, ee_pose]}\n"
        "train: {epochs: 2, batch_size: 32, warmup_steps: 1, device: cpu, val_fraction: 0.3}\n"
    )
    run = tmp_path / "run"
    assert main(["train-diffusion", "--data", str(tmp_path / "data"), "--out", str(run), "--config", str(cfg)]) == 0
    assert main(["eval", "--policy", str(run), "--episodes", "2", "--out", str(tmp_path / "ev"), "--no-animation"]) == 0
    metrics = json.loads((tmp_path / "ev" / "metrics.json").read_text())
    assert metrics["controller"] == "policy" and metrics["summary"]["rollouts"] == 2
    assert {"tracking.png", "rmse.png", "fingertips.png", "eval_config.json"} <= {p.name for p in (tmp_path / "ev").iterdir()}
    assert main(["eval", "--policy", str(run), "--episodes", "1", "--sampler", "ddim", "--steps", "2", "--fast-sampler", "gemm",
                 "--out", str(tmp_path / "ev-gemm"), "--no-animation"]) == 0
    assert json.loads((tmp_path / "ev-gemm" / "metrics.json").read_text())["summary"]["rollouts"] == 1
    tiny = str(tmp_path / "data" / "tiny.retarget.npz")
    for baseline in ("replay", "kinematic"):
        out = tmp_path / f"ev-{baseline}"
        assert main(["eval", "--baseline", baseline, "--data", tiny, "--episodes", "1", "--out", str(out), "--no-animation"]) == 0
        m = json.loads((out / "metrics.json").read_text())
        assert m["controller"] == baseline and m["per_episode"][0]["hold_source"] == "demo contacts"
    replay = json.loads((tmp_path / "ev-replay" / "metrics.json").read_text())["per_episode"][0]
    assert replay["success"]
    capsys.readouterr()
    assert main(["eval", "--policy", str(tmp_path / "nope")]) == 2
    assert "not a policy checkpoint" in capsys.readouterr().err
    assert main(["eval", "--policy", str(run), "--task", "no-such-task", "--no-animation"]) == 2
    assert "no episode has this task" in capsys.readouterr().err
    assert main(["train-diffusion", "--data", str(tmp_path / "data"), "--out", str(run), "--config", str(cfg)]) == 2
    assert "already holds a trained policy" in capsys.readouterr().err  # no silent overwrite of the trained run
    assert main(["train-diffusion", "--data", str(tmp_path / "missing"), "--out", str(run), "--overwrite"]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    assert load_episode(tiny).task == "tiny"


def test_tracking_plot_draws_the_success_threshold(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """tracking.png draws the per-finger rule success uses (retargeted miss + tolerance), not only the absolute tolerance."""
    from softact.policy import plots
    from softact.policy.evaluate import Rollout

    ep = episodes(1, frames=20)[0]
    ep.finger_loads = None  # every finger judged
    ep.fingertip_actual = ep.fingertip_target + np.array([0.006, 0.0, 0.0])  # the retargeted trajectory misses by 6 mm
    r = Rollout(ep, ep.actuation.copy(), ep.fingertip_target + np.array([0.0, 0.010, 0.0]), seed=0)  # 10 mm off
    cfg = EvalConfig(success_tolerance=0.005)
    m = r.metrics(cfg)
    assert m["success"] and m["absolute_on_target_fraction"] == 0.0  # relative rule passes, absolute fails
    figs: list = []
    monkeypatch.setattr(plots, "_save", lambda fig, path: figs.append(fig))
    plots.plot_tracking_errors(tmp_path / "t.png", [r], cfg.success_tolerance, "policy", per_episode=[m],
                               success_fraction=cfg.success_fraction)
    ax = figs[0].axes[0]
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    thr = lines["success threshold per finger (dashed) = retargeted miss + 5.0 mm"]
    np.testing.assert_allclose(thr.get_ydata(), 11.0, atol=1e-9)  # 6 mm miss + 5 mm tolerance
    assert max(lines["finger 0"].get_ydata()) < 11.0 and "absolute tolerance 5.0 mm (not the success rule)" in lines
    assert "success: on target 100% of hold (needs ≥ 90%)" in ax.get_title()


def test_summary_says_what_the_reference_is() -> None:
    """The printed RMSEs name their references: the unrefined demo fingertips and the refined contact targets."""
    from softact.policy.cli import summary_lines

    summary = {"rollouts": 2, "success_rate": 1.0, "rmse_reference_mean": 0.01224, "rmse_reference_var": 1.43e-7,
               "rmse_target_mean": 0.00581}
    lines = summary_lines({"controller": "replay", "summary": summary}, EvalConfig(success_tolerance=0.004))
    text = "\n".join(lines)
    assert "RMSE vs demo reference (fingertip_reference: mapped human fingertips, before Stage 2 refinement): 12.24 mm" in text
    assert "RMSE vs contact target (fingertip_target: Stage 2 refined targets that were tracked): 5.81 mm" in text
    assert "at most 4.0 mm farther from its contact target than the retargeted trajectory" in text


def test_one_rollout_has_no_variance(tmp_path: Path) -> None:
    """With one rollout the ddof-1 variance is undefined: null in valid metrics.json and 'n/a' when printed, not 0."""
    from softact.fileio import write_json_atomic
    from softact.policy.cli import summary_lines
    from softact.policy.evaluate import summarize

    s = summarize([{"rmse_reference": 0.012, "rmse_target": 0.006, "success": True, "on_target_fraction": 1.0}])
    assert s["rmse_reference_var"] is None and s["rmse_reference_std"] is None and s["rmse_target_var"] is None
    path = write_json_atomic(tmp_path / "m.json", {"summary": s})
    assert json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"invalid JSON constant {c}"))["summary"]["rmse_reference_var"] is None
    assert "variance n/a with 1 rollout" in "\n".join(summary_lines({"controller": "policy", "summary": s}, EvalConfig()))


def test_hold_phase_does_not_depend_on_the_working_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A demo recorded relative to the repository gives the same hold span from any cwd; a missing one is an error naming file and key."""
    from softact.errors import InputError
    from softact.fileio import save_npz_atomic
    from softact.policy.synthetic import episode_arrays

    repo = tmp_path / "repo"
    demo = tiny_demo(frames=12)
    save_demo(demo, repo / "demos" / "d.npz")
    ep = episodes(1, frames=12)[0]
    ep.demo = "demos/d.npz"  # as the shipped episodes record it: relative to the repository root
    f = save_npz_atomic(repo / "policies" / "p" / "episodes" / "e.npz", episode_arrays(ep))
    monkeypatch.chdir(repo)
    mask_repo, source_repo = hold_phase(load_episode("policies/p/episodes/e.npz"))
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.chdir(tmp_path / "elsewhere")
    mask_other, source_other = hold_phase(load_episode(f))
    assert source_repo == source_other == "demo contacts"
    assert mask_other.tolist() == mask_repo.tolist() == [t >= demo.contact_frame.min() for t in range(12)]
    (repo / "demos" / "d.npz").unlink()
    with pytest.raises(InputError, match=r"e\.npz: key 'demo': source demo 'demos/d.npz' not found; tried .*repo/demos/d\.npz"):
        hold_phase(load_episode(f))


def test_policy_of_another_frame_rate_is_refused() -> None:
    """Rolling a policy out against episodes of another fps is an error naming the key and both rates."""
    from softact.errors import InputError

    policy, _ = build_policy(tiny_run(), episodes(2), {"fps": 60.0})
    eps = episodes(1, frames=10)  # synthetic episodes run at 30 fps
    with pytest.raises(InputError, match=r"ep0: key 'fps': 30 1/s, but the policy was trained at 60 1/s"):
        evaluate(PolicyController(policy), QuasiStaticPlant(small_hand()), eps, policy.obs_layout, EvalConfig(episodes=1))


def test_eval_of_an_episode_of_another_hand_judges_it_on_the_plant(tmp_path: Path, caplog: pytest.LogCaptureFixture,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    """An episode retargeted for another hand is logged and its threshold comes from the plant: replay succeeds; run_eval returns, not prints, its lines."""
    import logging

    from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
    from softact.policy.cli import run_eval
    from softact.policy.synthetic import synthetic_episode

    rng = np.random.default_rng(3)
    other = QuasiStaticSpineHand(SpineHandConfig(num_fingers=2, num_capsules=3, capsule_length=0.03))  # the plant's is 0.02 m
    eps = [episodes(1, frames=12)[0], synthetic_episode(other, rng, num_frames=12, with_object=False, name="other")]
    files = write_episodes(tmp_path / "data", eps)
    with caplog.at_level(logging.WARNING, logger="softact.policy.evaluate"):
        lines = run_eval(policy_dir=None, data=[str(f) for f in files], task=None, episodes=2, out=str(tmp_path / "ev"),
                         baseline="replay", sampler=None, steps=None, seed=0, hand_kind="quasi-static", tolerance=0.005,
                         device="cpu", animate=False)
    assert capsys.readouterr().out == "" and lines[0].startswith("replay: 2 rollouts") and lines[-1] == f"wrote {tmp_path / 'ev'}"
    per = json.loads((tmp_path / "ev" / "metrics.json").read_text())["per_episode"]
    assert [m["threshold_from"] for m in per] == ["episode", "plant replay"]
    assert all(m["success"] for m in per)  # open-loop replay on the plant succeeds by construction
    assert any("ep1.npz: key 'hand'" in r.getMessage() and '"capsule_length": 0.03' in r.getMessage() for r in caplog.records)
