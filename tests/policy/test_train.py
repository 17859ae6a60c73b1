"""Training loop: run directory, resume, device errors, and a bimodal DDPM check."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from softact.errors import InputError
from softact.policy import DiffusionPolicy, DiffusionPolicyConfig
from softact.policy.model import DiffusionModel
from softact.policy.train import epoch_batches, resolve_device, train

from .helpers import episodes, tiny_run


def test_train_writes_run_directory(tmp_path: Path) -> None:
    """A short run writes the EMA policy, configs, metrics, loss plot and checkpoint; the policy loads."""
    res = train(tiny_run(), episodes(4), tmp_path / "run", progress=False, data_files=["a.npz"])
    out = tmp_path / "run"
    for name in ("config.json", "model.safetensors", "normalizer.safetensors", "train_config.json", "metrics.json", "loss.png"):
        assert (out / name).is_file(), name
    assert (out / "checkpoint" / "training_state.pt").is_file()
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["epochs_completed"] == 4 and len(metrics["train_loss_per_epoch"]) == 4
    assert [e for e, _ in res.val_loss] == [2, 4]
    meta = json.loads((out / "train_config.json").read_text())
    assert meta["data_files"] == ["a.npz"] and len(meta["val_episodes"]) == 1
    assert set(meta["val_episodes"]).isdisjoint(meta["train_episodes"])
    policy = DiffusionPolicy.from_pretrained(out)
    assert policy.obs_dim == 8 + 6 + 9 + 9


def test_resume_continues_lr_schedule_and_weights(tmp_path: Path) -> None:
    """Stopping mid-epoch records the partial epoch's loss; resuming gives the same LR sequence and final weights as one run."""
    eps = episodes(3)
    full = train(tiny_run(), eps, tmp_path / "full", progress=False)
    part = train(tiny_run(max_steps=5), eps, tmp_path / "part", progress=False)
    assert part.steps == 5 and part.lr == full.lr[:5]
    per_epoch = full.steps // full.epochs
    assert part.partial_steps == 5 - per_epoch * part.epochs > 0 and np.isfinite(part.partial_loss)
    assert json.loads((tmp_path / "part" / "metrics.json").read_text())["partial_epoch_loss"] == part.partial_loss
    rest = train(tiny_run(), eps, tmp_path / "part", resume=True, progress=False)
    assert rest.steps == full.steps and rest.partial_loss is None and full.partial_loss is None
    assert rest.lr == full.lr[5:]
    assert rest.train_loss == pytest.approx(full.train_loss, rel=1e-6)
    a = DiffusionPolicy.from_pretrained(tmp_path / "full").model.state_dict()
    b = DiffusionPolicy.from_pretrained(tmp_path / "part").model.state_dict()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-6, atol=1e-7)
    assert max(full.lr) == pytest.approx(1e-4)


def test_fresh_run_refuses_to_overwrite_a_policy(tmp_path: Path) -> None:
    """A second fresh run into a folder holding a policy is refused (model untouched) unless overwrite=True."""
    run = tmp_path / "r"
    (run).mkdir()
    (run / "stage.json").write_text("{}")  # a study stage folder: foreign files alone do not block a run
    train(tiny_run(max_steps=3), episodes(2), run, progress=False)
    before = (run / "model.safetensors").read_bytes()
    with pytest.raises(InputError, match=r"already holds a trained policy or checkpoint \(config.json, model.safetensors, checkpoint\).*--overwrite"):
        train(tiny_run(max_steps=1), episodes(2), run, progress=False)
    assert (run / "model.safetensors").read_bytes() == before
    again = train(tiny_run(max_steps=1), episodes(2), run, overwrite=True, progress=False)
    assert again.steps == 1 and json.loads((run / "metrics.json").read_text())["steps"] == 1


def test_resume_rejects_other_config(tmp_path: Path) -> None:
    """Resuming with a different schedule or policy is refused, naming the field."""
    train(tiny_run(max_steps=2), episodes(2), tmp_path / "r", progress=False)
    with pytest.raises(InputError, match="train.lr"):
        train(tiny_run(lr=3e-4), episodes(2), tmp_path / "r", resume=True, progress=False)
    with pytest.raises(InputError, match="no checkpoint"):
        train(tiny_run(), episodes(2), tmp_path / "empty", resume=True, progress=False)


def test_resume_rejects_other_data_and_training_settings(tmp_path: Path) -> None:
    """Resuming on other episodes, with another EMA decay, augmentation or LR-schedule length is refused naming both values."""
    import dataclasses

    from softact.policy.config import AugmentConfig

    run = tmp_path / "r"
    train(tiny_run(max_steps=2), episodes(2), run, progress=False)
    with pytest.raises(InputError, match="data_hash = '[0-9a-f]{64}' differs from the checkpoint's '[0-9a-f]{64}'"):
        train(tiny_run(), episodes(2, seed=1), run, resume=True, progress=False)
    with pytest.raises(InputError, match="num_train_windows = .* differs"):
        train(tiny_run(), episodes(2, frames=30), run, resume=True, progress=False)
    with pytest.raises(InputError, match="train.ema_decay = 0.99 differs from the checkpoint's 0.999"):
        train(tiny_run(ema_decay=0.99), episodes(2), run, resume=True, progress=False)
    for field, value in (("ema_power", 0.5), ("weight_decay", 0.0), ("grad_clip_norm", None), ("val_fraction", 0.5)):
        with pytest.raises(InputError, match=f"train.{field} = {value!r} differs"):
            train(tiny_run(**{field: value}), episodes(2), run, resume=True, progress=False)
    with pytest.raises(InputError, match="augment.copies = 1 differs from the checkpoint's 0"):
        train(dataclasses.replace(tiny_run(), augment=AugmentConfig(copies=1)), episodes(2), run, resume=True, progress=False)
    with pytest.raises(InputError, match="schedule_steps = .* set train.schedule_steps"):
        train(tiny_run(epochs=6), episodes(2), run, resume=True, progress=False)


def test_resume_refuses_another_device_type() -> None:
    """A checkpoint written on CUDA does not resume on the CPU (its noise-generator state is CUDA's), naming both."""
    from softact.policy.train import check_resume

    cfg = tiny_run()
    check_resume(Path("ck"), cfg, tiny_run(device="auto"), {"device_type": "cpu"}, {"device_type": "cpu"})
    with pytest.raises(InputError, match="device_type = 'cpu' differs from the checkpoint's 'cuda'"):
        check_resume(Path("ck"), cfg, cfg, {"device_type": "cuda"}, {"device_type": "cpu"})


def test_resume_may_extend_training_and_uses_the_checkpoint_normaliser(tmp_path: Path) -> None:
    """With a fixed schedule_steps, more epochs resume; the normaliser comes from the checkpoint, not a refit."""
    from softact.policy.normalize import MinMaxNormalizer

    run = tmp_path / "r"
    first = train(tiny_run(schedule_steps=20, max_steps=3, val_every_epochs=100), episodes(2), run, progress=False)
    raw = run / "checkpoint" / "raw"
    norm = MinMaxNormalizer.load(raw)
    shifted = MinMaxNormalizer(norm.obs_min - 1.0, norm.obs_max + 1.0, norm.action_min - 0.5, norm.action_max + 0.5)
    shifted.save(raw)
    more = train(tiny_run(schedule_steps=20, epochs=6, val_every_epochs=100, checkpoint_every_epochs=100), episodes(2), run,
                 resume=True, progress=False)
    assert more.epochs == 6 and more.steps > first.steps
    back = DiffusionPolicy.from_pretrained(run).normalizer.stats()
    for k, v in shifted.stats().items():
        assert torch.equal(back[k], v), k


def test_saved_policy_and_validation_use_the_ema_weights(tmp_path: Path) -> None:
    """model.safetensors equals the EMA shadow (not checkpoint/raw); the last validation loss is the EMA policy's."""
    from softact.policy.data import WindowDataset
    from softact.policy.train import validation_loss

    eps = episodes(3)
    res = train(tiny_run(), eps, tmp_path / "run", progress=False)
    out = tmp_path / "run"
    saved = DiffusionPolicy.from_pretrained(out)
    raw = DiffusionPolicy.from_pretrained(out / "checkpoint" / "raw")
    state = torch.load(out / "checkpoint" / "training_state.pt", map_location="cpu", weights_only=True)
    shadow = state["ema"]["shadow_params"]
    names = [n for n, _ in saved.model.named_parameters()]
    assert len(shadow) == len(names) and state["ema"]["optimization_step"] == res.steps
    params = dict(saved.model.named_parameters())
    for name, ema_p in zip(names, shadow):
        assert torch.equal(params[name].detach(), ema_p), name
    assert max(float((params[n] - p).detach().abs().max()) for n, p in raw.model.named_parameters()) > 1e-6
    meta = json.loads((out / "train_config.json").read_text())
    val = WindowDataset([e for e in eps if e.name in meta["val_episodes"]], saved.obs_layout, horizon=8, n_obs_steps=2, n_action_steps=4)
    epoch, loss = res.val_loss[-1]
    assert epoch == 4
    assert loss == pytest.approx(validation_loss(saved, val, torch.device("cpu"), seed=2), rel=1e-6)
    assert loss != pytest.approx(validation_loss(raw, val, torch.device("cpu"), seed=2), rel=1e-4)


def test_resume_recovers_a_checkpoint_left_by_an_interrupted_swap(tmp_path: Path) -> None:
    """A crash between the two renames of the checkpoint swap leaves only .checkpoint.*.old: resume restores it and continues."""
    import os

    eps = episodes(2)
    full = train(tiny_run(), eps, tmp_path / "full", progress=False)
    run = tmp_path / "r"
    train(tiny_run(max_steps=3), eps, run, progress=False)
    os.replace(run / "checkpoint", run / ".checkpoint.x1y2.old")  # the first rename of the swap happened ...
    (run / ".checkpoint.z3w4.tmp").mkdir()  # ... the new build never moved into place
    rest = train(tiny_run(), eps, run, resume=True, progress=False)
    assert rest.steps == full.steps and rest.lr == full.lr[3:]
    assert (run / "checkpoint" / "training_state.pt").is_file()
    assert not list(run.glob(".checkpoint.*.old"))


def test_recover_staged_removes_a_stale_old_copy(tmp_path: Path) -> None:
    """A crash after the swap (target in place, .old not yet removed) only leaves the .old to clean up."""
    from softact.policy.policy import recover_staged

    (tmp_path / "ck").mkdir()
    (tmp_path / "ck" / "new").write_text("new")
    (tmp_path / ".ck.a.old").mkdir()
    assert recover_staged(tmp_path / "ck") is None
    assert (tmp_path / "ck" / "new").read_text() == "new" and not (tmp_path / ".ck.a.old").exists()
    assert recover_staged(tmp_path / "missing") is None


def test_missing_cuda_is_an_error() -> None:
    """Explicitly asking for CUDA without it is an InputError; auto falls back to CPU."""
    if torch.cuda.is_available():
        pytest.skip("CUDA present")
    with pytest.raises(InputError, match="CUDA is not available"):
        resolve_device("cuda")
    assert resolve_device("auto").type == "cpu"


def test_epoch_batches_cover_and_split_evenly() -> None:
    """Batches are a permutation prefix, sized by the global batch, a multiple of the world size."""
    b = epoch_batches(23, 8, 2, seed=0, epoch=1)
    assert [len(x) for x in b] == [8, 8, 6]
    assert len(set(np.concatenate(b))) == 22
    assert [len(x) for x in epoch_batches(5, 256, 1, 0, 0)] == [5]
    assert [len(x) for x in epoch_batches(2, 8, 2, 0, 0)] == [2]


def test_fewer_windows_than_ddp_processes_is_an_error() -> None:
    """One window over two DDP processes gives no batch: an InputError naming batch size, world size and window count."""
    with pytest.raises(InputError, match=r"1 training window\(s\) cannot fill one step of train.batch_size = 8 over 2 DDP processes"):
        epoch_batches(1, 8, 2, seed=0, epoch=0)


def test_ddpm_learns_both_modes_of_bimodal_actions() -> None:
    """A tiny DDPM fit to actions of ±0.8 (equal odds) samples both modes and little in between."""
    torch.manual_seed(0)
    cfg = DiffusionPolicyConfig(horizon=4, n_obs_steps=1, n_action_steps=1, diffusion_step_embed_dim=16, down_dims=(16, 32),
                                n_groups=8, kernel_size=3, num_train_timesteps=50)
    model = DiffusionModel(cfg, obs_dim=1, action_dim=1)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(1)
    for _ in range(300):
        sign = torch.where(torch.rand(128, 1, 1, generator=gen) < 0.5, -1.0, 1.0)
        action = 0.8 * sign.expand(128, 4, 1)
        loss = model.compute_loss(torch.zeros(128, 1, 1), action, generator=gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    x = model.conditional_sample(torch.zeros(400, 1, 1), generator=torch.Generator().manual_seed(2))[:, :, 0]
    m = x.mean(dim=1)
    pos, neg = float((m > 0.5).float().mean()), float((m < -0.5).float().mean())
    # Each mode holds half the mass: with 400 samples a fair split lies in [0.4, 0.6] with overwhelming odds.
    assert 0.3 < pos < 0.7 and 0.3 < neg < 0.7
    assert pos + neg > 0.9
    assert float(x.std(dim=1).mean()) < 0.1  # each sampled sequence commits to one mode


def test_resume_at_the_step_budget_takes_no_further_step(tmp_path: Path) -> None:
    """max_steps is checked before each step: resuming a 5-step run with max_steps=5 keeps it at exactly 5 optimiser steps."""
    eps = episodes(3)
    first = train(tiny_run(max_steps=5), eps, tmp_path / "r", progress=False)
    again = train(tiny_run(max_steps=5), eps, tmp_path / "r", resume=True, progress=False)
    assert first.steps == again.steps == 5 and again.lr == []
    assert again.partial_steps == first.partial_steps and again.partial_loss == pytest.approx(first.partial_loss)
    assert json.loads((tmp_path / "r" / "metrics.json").read_text())["steps"] == 5
    more = train(tiny_run(max_steps=7), eps, tmp_path / "r", resume=True, progress=False)
    assert more.steps == 7 and len(more.lr) == 2


def test_overwrite_sets_the_previous_run_aside_before_writing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An overwrite that dies before its first checkpoint leaves only its own files, never the old policy beside its config."""
    import softact.policy.train as train_mod

    run = tmp_path / "r"
    run.mkdir()
    (run / "stage.json").write_text("{}")  # a study stage's own record stays
    train(tiny_run(max_steps=3), episodes(2), run, progress=False)

    def crash(*args: object, **kwargs: object) -> None:
        raise RuntimeError("killed")

    monkeypatch.setattr(train_mod, "_save_state", crash)
    with pytest.raises(RuntimeError, match="killed"):
        train(tiny_run(max_steps=1), episodes(2), run, overwrite=True, progress=False)
    assert {p.name for p in run.iterdir() if not p.name.startswith(".")} == {"stage.json", "train_config.json"}
    assert json.loads((run / "train_config.json").read_text())["config"]["train"]["max_steps"] == 1
    (aside,) = run.glob(".previous-*")
    assert {"model.safetensors", "metrics.json", "loss.png", "checkpoint"} <= {p.name for p in aside.iterdir()}
    monkeypatch.undo()
    again = train(tiny_run(max_steps=1), episodes(2), run, overwrite=True, progress=False)
    assert again.steps == 1 and json.loads((run / "metrics.json").read_text())["steps"] == 1
    assert not list(run.glob(".previous-*")) and (run / "stage.json").is_file()


def test_cli_resume_takes_the_config_from_the_checkpoint(tmp_path: Path) -> None:
    """run_train --resume without --config continues with the checkpoint's config, not a rewritten train_config.json."""
    from softact.config import config_to_dict
    from softact.policy.cli import run_train

    from .helpers import write_episodes

    write_episodes(tmp_path / "data", episodes(2))
    cfg = tmp_path / "c.yaml"
    cfg.write_text(json.dumps(config_to_dict(tiny_run(max_steps=2))))
    run = tmp_path / "r"
    run_train(data=[str(tmp_path / "data")], out=str(run), config=str(cfg), overrides=[], resume=False)
    meta = json.loads((run / "train_config.json").read_text())
    meta["config"]["train"]["lr"] = 0.5  # e.g. left by another run's start
    (run / "train_config.json").write_text(json.dumps(meta))
    lines = run_train(data=[str(tmp_path / "data")], out=str(run), config=None, overrides=["train.max_steps=3"], resume=True)
    assert lines[0].startswith("trained") and "(3 steps)" in lines[0]
    assert json.loads((run / "checkpoint" / "train_config.json").read_text())["config"]["train"]["lr"] == pytest.approx(1e-4)


def test_checkpoint_is_synced_and_has_normal_permissions(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """training_state.pt is fsynced before the checkpoint swap, and checkpoint/ gets 0o777 & ~umask, not mkdtemp's 0o700."""
    import softact.fileio as fileio

    synced: list[str] = []
    real = fileio._fsync_path

    def spy(path: Path, *, directory: bool = False) -> None:
        synced.append(Path(path).name)
        real(path, directory=directory)

    monkeypatch.setattr(fileio, "_fsync_path", spy)
    train(tiny_run(max_steps=1), episodes(2), tmp_path / "r", progress=False)
    assert "training_state.pt" in synced
    mode = (tmp_path / "r" / "checkpoint").stat().st_mode & 0o777
    assert mode == 0o777 & ~fileio.current_umask()


def test_training_refuses_episodes_of_another_frame_rate(tmp_path: Path) -> None:
    """Mixed fps is an error naming the episode and both rates (the policy records only the first's)."""
    eps = episodes(2)
    eps[1].fps = 60.0
    with pytest.raises(InputError, match=r"ep1: key 'fps': 60 1/s, but ep0 has 30 1/s"):
        train(tiny_run(max_steps=1), eps, tmp_path / "r", progress=False)
    assert not (tmp_path / "r").exists()
