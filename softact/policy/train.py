"""Training of the diffusion policy: one process, or DistributedDataParallel under ``torchrun``.

A run directory holds::

    config.json, model.safetensors, normalizer.safetensors   the EMA policy (DiffusionPolicy.from_pretrained)
    train_config.json     the full run config, data files, split, versions
    metrics.json          losses per epoch, validation losses, throughput
    loss.png              loss curves
    checkpoint/           resumable state (raw weights, EMA, AdamW, LR schedule, RNG, the run config), swapped in atomically

``overwrite`` first moves a previous run's outputs (the files above) into a hidden
``.previous-*`` folder, before the new run writes anything, and deletes that folder once the new
run has written its own: a run stopped in between leaves the new run's files beside the hidden
old ones, never a mix of both. A resume continues with the config stored in the checkpoint.

Determinism: window order per epoch comes from ``np.random.default_rng([seed, epoch])``; diffusion noise and steps are
drawn for the whole global batch from one generator (identical on every DDP rank, each rank takes
its slice), so a DDP run sees the same samples as a one-process run with the same global batch,
and a resumed run continues exactly where the checkpoint stopped.
"""

from __future__ import annotations

import logging
import os
import platform
import shutil
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from softact.config import config_from_dict, config_to_dict
from softact.errors import InputError
from softact.fileio import atomic_path, write_json_atomic
from softact.policy.config import DiffusionTrainConfig
from softact.policy.data import Episode, WindowDataset, check_training_episodes, resolve_features, split_episodes
from softact.policy.normalize import MinMaxNormalizer
from softact.policy.policy import DiffusionPolicy, recover_staged, staged_directory

log = logging.getLogger(__name__)

STATE_FILE = "training_state.pt"


def resolve_device(name: str, local_rank: int = 0) -> torch.device:
    """'auto' → CUDA when present else CPU; an explicit CUDA request without CUDA is an error.

    Raises:
        InputError: ``name`` asks for a CUDA device that is not available.
    """
    if name == "auto":
        return torch.device(f"cuda:{local_rank}") if torch.cuda.is_available() else torch.device("cpu")
    if name.startswith("cuda"):
        if not torch.cuda.is_available():
            raise InputError(f"train.device: '{name}' requested but CUDA is not available (use 'auto' or 'cpu')")
        dev = torch.device(name if ":" in name else f"cuda:{local_rank}")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise InputError(f"train.device: '{name}' requested but only {torch.cuda.device_count()} CUDA device(s) exist")
        return dev
    if name == "cpu":
        return torch.device("cpu")
    raise InputError(f"train.device: expected 'auto', 'cpu', 'cuda' or 'cuda:N', got {name!r}")


@dataclass
class DistInfo:
    """Process-group facts (world size 1 without ``torchrun``)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        """Rank 0 writes files and shows progress."""
        return self.rank == 0


def init_distributed(device_name: str, backend: str | None = None) -> DistInfo:
    """Join the process group set up by ``torchrun`` (``WORLD_SIZE`` > 1), else stay single-process.

    Args:
        device_name: The configured device (selects NCCL for CUDA, gloo for CPU, unless ``backend``).
        backend: Force a backend (e.g. 'gloo').
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    import torch.distributed as dist

    rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        use_cuda = device_name != "cpu" and torch.cuda.is_available()
        if use_cuda:
            torch.cuda.set_device(local)
        dist.init_process_group(backend=backend or ("nccl" if use_cuda else "gloo"))
    return DistInfo(rank=rank, world_size=world, local_rank=local)


def source_name(ep: Episode) -> str:
    """The source episode of an augmented copy (its name up to ``#``), else the episode's name."""
    return ep.name.split("#", 1)[0]


def rank_slice(batch_size: int, info: DistInfo) -> slice:
    """This rank's contiguous part of a global batch (the batch size is a multiple of the world size)."""
    per = batch_size // info.world_size
    return slice(info.rank * per, (info.rank + 1) * per)


def epoch_batches(num_windows: int, batch_size: int, world_size: int, seed: int, epoch: int) -> list[np.ndarray]:
    """Global batches of window indices for one epoch (shuffled by ``np.random.default_rng([seed, epoch])``).

    The last partial batch is truncated to a multiple of ``world_size`` (dropped if empty), so
    every rank gets the same number of samples and the DDP mean equals the global mean.

    Raises:
        InputError: Fewer windows than DDP processes (no batch at all: every process needs one window per step).
    """
    if num_windows < world_size:
        raise InputError(f"train: {num_windows} training window(s) cannot fill one step of train.batch_size = {batch_size} over "
                         f"{world_size} DDP processes (each needs at least one window per step): use at most {num_windows} "
                         "process(es) or more/longer episodes")
    perm = np.random.default_rng([seed, epoch]).permutation(num_windows)
    size = max(world_size, (min(batch_size, num_windows) // world_size) * world_size)
    out = []
    for start in range(0, num_windows, size):
        b = perm[start : start + size]
        b = b[: (len(b) // world_size) * world_size]
        if len(b):
            out.append(b)
    return out


@dataclass
class TrainResult:
    """Outcome of :func:`train`."""

    out_dir: Path
    """Run directory."""
    steps: int
    """Optimiser steps done in total."""
    epochs: int
    """Epochs completed."""
    train_loss: list[float] = field(default_factory=list)
    """Mean training loss of each completed epoch."""
    partial_loss: float | None = None
    """Mean training loss of the steps of the epoch a step budget (``max_steps``) cut short; None when
    the run ended on an epoch boundary."""
    partial_steps: int = 0
    """Steps of that unfinished epoch done so far (with those of the run it resumed)."""
    val_loss: list[tuple[int, float]] = field(default_factory=list)
    """``(epoch, loss)`` of each validation (EMA weights)."""
    lr: list[float] = field(default_factory=list)
    """Learning rate used at every optimiser step of this process' lifetime."""


def _windows_tensor(ds: WindowDataset, device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    return (torch.as_tensor(ds.obs, device=device), torch.as_tensor(ds.action, device=device), torch.as_tensor(ds.index, device=device))


def _gather(obs: torch.Tensor, act: torch.Tensor, index: torch.Tensor, rows: torch.Tensor, n_obs: int) -> tuple[torch.Tensor, torch.Tensor]:
    idx = index[rows]
    return obs[idx[:, :n_obs]], act[idx]


@torch.no_grad()
def validation_loss(policy: DiffusionPolicy, ds: WindowDataset, device: torch.device, seed: int, batch_size: int = 1024) -> float:
    """Mean diffusion loss over every window of ``ds`` with noise from a fixed seed."""
    obs, act, index = _windows_tensor(ds, device)
    gen = torch.Generator(device=device).manual_seed(seed)
    total, count = 0.0, 0
    was_training = policy.training
    policy.eval()
    for start in range(0, len(ds), batch_size):
        rows = torch.arange(start, min(start + batch_size, len(ds)), device=device)
        o, a = _gather(obs, act, index, rows, policy.config.n_obs_steps)
        total += float(policy.compute_loss(o, a, generator=gen)) * len(rows)
        count += len(rows)
    policy.train(was_training)
    return total / max(count, 1)


def build_policy(config: DiffusionTrainConfig, train_episodes: Sequence[Episode], metadata: dict[str, Any]) -> tuple[DiffusionPolicy, WindowDataset]:
    """Feature layout, windows, fitted normaliser and a freshly initialised policy."""
    pc = config.policy
    layout = resolve_features(pc.obs_features, train_episodes)
    ds = WindowDataset(train_episodes, layout, horizon=pc.horizon, n_obs_steps=pc.n_obs_steps, n_action_steps=pc.n_action_steps)
    norm = MinMaxNormalizer.fit(ds.obs, ds.action)
    ep = train_episodes[0]
    return DiffusionPolicy(pc, norm, layout, (ep.num_fingers, ep.actuation_dim), metadata), ds


def plot_losses(path: Path, train_loss: Sequence[float], val_loss: Sequence[tuple[int, float]], title: str) -> None:
    """Write the loss-curve PNG atomically (Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(np.arange(1, len(train_loss) + 1), train_loss, label="train (epoch mean)")
    if val_loss:
        e, v = zip(*val_loss)
        ax.plot(e, v, "o-", label="validation (EMA)")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("diffusion loss (MSE)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


RUN_MARKERS = ("config.json", "model.safetensors", "checkpoint")
"""Entries of a run directory that mean it already holds a trained policy or a resumable checkpoint."""

RUN_OUTPUTS = ("config.json", "model.safetensors", "normalizer.safetensors", "checkpoint", "train_config.json", "metrics.json",
               "loss.png")
"""Everything :func:`train` writes into a run directory (besides the hidden leftovers of a checkpoint swap),
the policy's own files first."""


def set_aside_previous_run(out_dir: str | os.PathLike[str]) -> Path | None:
    """Move a previous run's outputs out of the way of a fresh run (``overwrite``).

    Every entry of :data:`RUN_OUTPUTS` (and any ``.checkpoint.*`` left by an interrupted checkpoint
    swap) is renamed into a new hidden folder ``out_dir/.previous-*``: one rename per entry, the
    policy files first, nothing written or deleted, so a crash leaves at worst some of the old files
    in place and the rest in the hidden folder, and the new run overwrites whatever stayed. Hidden
    folders left by earlier interrupted overwrites are deleted. Other files (e.g. a study stage's
    own records) are not touched.

    Returns:
        The hidden folder holding the previous outputs (delete it once the new run is written), or
        None when there was nothing to move.
    """
    out = Path(out_dir)
    if not out.is_dir():
        return None
    for stale in out.glob(".previous-*"):
        log.warning("removing %s, left over from an interrupted --overwrite", stale)
        shutil.rmtree(stale, ignore_errors=True)
    entries = [out / name for name in RUN_OUTPUTS if (out / name).exists() or (out / name).is_symlink()]
    entries += sorted(p for p in out.glob(".checkpoint.*") if p.is_dir())
    if not entries:
        return None
    aside = Path(tempfile.mkdtemp(prefix=".previous-", dir=out))
    for entry in entries:
        os.replace(entry, aside / entry.name)
    log.info("--overwrite: moved the previous run's %s to %s (deleted when the new run is written)",
             ", ".join(e.name for e in entries), aside)
    return aside


def saved_run_config(out_dir: str | os.PathLike[str]) -> tuple[dict[str, Any], str] | None:
    """The run config a resume of ``out_dir`` continues with, and the file it came from.

    The checkpoint's own copy is the source of truth (``checkpoint/train_config.json``, or the
    ``config`` of ``checkpoint/training_state.pt`` for a checkpoint written before that file
    existed); the run directory's ``train_config.json`` is only the fallback (e.g. while an
    interrupted checkpoint swap awaits :func:`~softact.policy.policy.recover_staged`).

    Returns:
        ``(config dict, source path)``, or None when the directory holds neither.

    Raises:
        InputError: A config file that is not valid JSON or lacks the key 'config'.
    """
    import json

    out = Path(out_dir)
    state = out / "checkpoint" / STATE_FILE
    for path in (out / "checkpoint" / "train_config.json", None, out / "train_config.json"):
        if path is None:
            if state.is_file():
                return dict(torch.load(state, map_location="cpu", weights_only=True)["config"]), str(state)
            continue
        if not path.is_file():
            continue
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise InputError(f"{path}: not valid JSON ({exc})") from exc
        if not isinstance(data, dict) or not isinstance(data.get("config"), dict):
            raise InputError(f"{path}: missing key 'config' (the run config)")
        return data["config"], str(path)
    return None


def check_run_dir(out_dir: str | os.PathLike[str], *, resume: bool, overwrite: bool) -> None:
    """Refuse to start a fresh run over a directory that already holds a policy or checkpoint.

    Args:
        out_dir: Run directory.
        resume: The run continues ``out_dir/checkpoint`` (then existing files are expected).
        overwrite: Replace what is there (:func:`train` sets the previous outputs aside first: :func:`set_aside_previous_run`).

    Raises:
        InputError: ``out_dir`` holds any of :data:`RUN_MARKERS` and neither ``resume`` nor
            ``overwrite`` is set.
    """
    out = Path(out_dir)
    if resume or overwrite:
        return
    found = [name for name in RUN_MARKERS if (out / name).exists()]
    if found:
        raise InputError(f"--out {out}: already holds a trained policy or checkpoint ({', '.join(found)}); "
                         "pass --resume to continue that run, --overwrite to replace it, or choose another --out")


def train(
    config: DiffusionTrainConfig, episodes: Sequence[Episode], out_dir: str | os.PathLike[str], *,
    resume: bool = False, overwrite: bool = False, data_files: Sequence[str] = (), progress: bool = True,
    backend: str | None = None,
) -> TrainResult:
    """Train a diffusion policy on ``episodes`` and write the run directory.

    Args:
        config: Run config (policy, train, augment).
        episodes: Episodes (already augmented, if augmentation is wanted); split episode-wise here.
        out_dir: Run directory.
        resume: Continue from ``out_dir/checkpoint`` (the LR schedule, EMA, optimiser and RNG continue).
        overwrite: Start afresh even if ``out_dir`` already holds a policy or checkpoint (without it,
            and without ``resume``, such a directory is refused: :func:`check_run_dir`). The previous
            run's outputs are moved into a hidden ``.previous-*`` folder before anything is written
            and that folder is deleted once this run's outputs are (:func:`set_aside_previous_run`).
        data_files: Source files, recorded in ``train_config.json``.
        progress: Show a tqdm bar (rank 0 only).
        backend: Force the DDP backend (e.g. 'gloo'); default NCCL on CUDA, gloo on CPU.

    Raises:
        InputError: Bad data (among others episodes of another layout, frame rate or hand model
            kind than the first: :func:`~softact.policy.data.check_training_episodes`), device, an
            incompatible checkpoint on resume, or an ``out_dir`` that already holds a policy while
            neither ``resume`` nor ``overwrite`` is set.
    """
    if resume and overwrite:
        raise InputError("train: resume and overwrite exclude each other (continue the run, or replace it)")
    check_run_dir(out_dir, resume=resume, overwrite=overwrite)
    from diffusers.optimization import get_cosine_schedule_with_warmup
    from diffusers.training_utils import EMAModel
    from tqdm import tqdm

    tc = config.train
    out = Path(out_dir)
    info = init_distributed(tc.device, backend)
    device = resolve_device(tc.device, info.local_rank)
    if tc.batch_size % info.world_size:
        raise InputError(f"train.batch_size: {tc.batch_size} is not divisible by the {info.world_size} DDP processes")
    if resume:
        if info.is_main:
            recover_staged(out / "checkpoint")  # a crash while the last checkpoint was swapped in; rank 0 only
        if info.world_size > 1:
            import torch.distributed as dist

            dist.barrier()  # no rank reads the checkpoint before it is repaired
    episodes = list(episodes)
    check_training_episodes(episodes)  # one layout, frame rate and hand model kind: the metadata below records the first's
    # Split by source: augmented copies ("<source>#augK") stay on the side of their source episode.
    groups = list(dict.fromkeys(source_name(e) for e in episodes))
    train_g, val_g = split_episodes(len(groups), tc.val_fraction, tc.seed)
    val_names = {groups[i] for i in val_g}
    train_eps = [e for e in episodes if source_name(e) not in val_names]
    val_eps = [e for e in episodes if source_name(e) in val_names]
    metadata = {
        "hand": train_eps[0].hand, "fps": train_eps[0].fps, "tasks": sorted({e.task for e in episodes}),
        "train_episodes": [e.name for e in train_eps], "val_episodes": [e.name for e in val_eps],
    }
    torch.manual_seed(tc.seed)
    policy, ds = build_policy(config, train_eps, metadata)
    val_ds = WindowDataset(val_eps, policy.obs_layout, horizon=config.policy.horizon, n_obs_steps=config.policy.n_obs_steps,
                           n_action_steps=config.policy.n_action_steps) if val_eps else None
    policy.to(device).train()
    params = list(policy.model.parameters())
    optimizer = torch.optim.AdamW(params, lr=tc.lr, betas=tc.betas, weight_decay=tc.weight_decay)
    first_epoch = epoch_batches(len(ds), tc.batch_size, info.world_size, tc.seed, 0)
    steps_per_epoch = len(first_epoch)
    schedule_steps = tc.schedule_steps or tc.epochs * steps_per_epoch
    # What a resumed run must find unchanged besides the config (stored with every checkpoint).
    facts = {"num_train_windows": len(ds), "num_val_windows": len(val_ds) if val_ds else 0, "steps_per_epoch": steps_per_epoch,
             "samples_per_epoch": int(sum(len(b) for b in first_epoch)), "schedule_steps": schedule_steps,
             "device_type": device.type, "data_hash": data_hash(ds, val_ds, [*metadata["train_episodes"], "|", *metadata["val_episodes"]])}
    scheduler = get_cosine_schedule_with_warmup(optimizer, num_warmup_steps=tc.warmup_steps, num_training_steps=schedule_steps)
    ema = EMAModel(params, decay=tc.ema_decay, use_ema_warmup=True, power=tc.ema_power, inv_gamma=1.0, foreach=True)
    noise_gen = torch.Generator(device=device).manual_seed(tc.seed + 1)
    result = TrainResult(out_dir=out, steps=0, epochs=0)
    epoch, batch_in_epoch = 0, 0
    pending: list[float] = []  # losses of a partly done epoch (a run stopped by max_steps)
    previous: Path | None = None
    if overwrite and info.is_main:
        previous = set_aside_previous_run(out)  # before this run writes anything
    if resume:
        epoch, batch_in_epoch, pending = _load_state(out, config, facts, policy, optimizer, scheduler, ema, noise_gen, result, device)
    ddp_model: torch.nn.Module = policy
    if info.world_size > 1:
        from torch.nn.parallel import DistributedDataParallel

        ddp_model = DistributedDataParallel(policy, device_ids=[device.index] if device.type == "cuda" else None)
    obs_t, act_t, index_t = _windows_tensor(ds, device)
    n_obs = config.policy.n_obs_steps
    h, da = config.policy.horizon, policy.action_dim
    if info.is_main:
        write_json_atomic(out / "train_config.json", {
            "config": config_to_dict(config), "data_files": [str(f) for f in data_files], "num_episodes": len(episodes),
            "num_train_windows": len(ds), "num_val_windows": len(val_ds) if val_ds else 0, "steps_per_epoch": steps_per_epoch,
            "schedule_steps": schedule_steps, "data_hash": facts["data_hash"], "world_size": info.world_size, "device": str(device), **metadata,
            "versions": _versions(),
        })
    # With a step budget the run ends after ceil(max_steps / steps_per_epoch) epochs, not tc.epochs.
    bar_epochs = tc.epochs if tc.max_steps is None else min(tc.epochs, -(-tc.max_steps // max(steps_per_epoch, 1)))
    bar = tqdm(total=bar_epochs, initial=min(epoch, bar_epochs), desc="train-diffusion", unit="epoch",
               disable=not (progress and info.is_main))
    t0, samples = time.perf_counter(), 0

    def budget_spent() -> bool:
        return tc.max_steps is not None and result.steps >= tc.max_steps

    stop = budget_spent()  # a resumed run that already did max_steps steps takes none
    if stop:
        log.info("train.max_steps = %d: the run already did %d steps, none taken", tc.max_steps, result.steps)
    while epoch < tc.epochs and not stop:
        batches = epoch_batches(len(ds), tc.batch_size, info.world_size, tc.seed, epoch)
        # One host-to-device copy per epoch: a pageable copy per step would synchronise the stream.
        order = torch.as_tensor(np.concatenate(batches), device=device)
        bounds = np.concatenate([[0], np.cumsum([len(x) for x in batches])])
        # Per-step losses stay on the device (0-d tensors; floats after a resume) until the epoch
        # ends, so the loop never waits for the GPU.
        losses: list[torch.Tensor | float]
        losses, pending = list(pending), []
        for bi in range(batch_in_epoch, len(batches)):
            if budget_spent():  # checked before every step, not only after one
                stop = True
                batch_in_epoch = bi
                pending = [float(x) for x in losses]
                break
            rows = order[bounds[bi] : bounds[bi + 1]]
            b = len(rows)
            noise = torch.randn((b, h, da), device=device, generator=noise_gen)
            steps = torch.randint(0, config.policy.num_train_timesteps, (b,), device=device, generator=noise_gen)
            sl = rank_slice(b, info)
            o, a = _gather(obs_t, act_t, index_t, rows[sl], n_obs)
            loss = ddp_model(o, a, noise=noise[sl], timesteps=steps[sl])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if tc.grad_clip_norm is not None:
                torch.nn.utils.clip_grad_norm_(params, tc.grad_clip_norm)
            result.lr.append(float(scheduler.get_last_lr()[0]))
            optimizer.step()
            scheduler.step()
            ema.step(params)
            result.steps += 1
            samples += b
            losses.append(loss.detach())
            if tc.max_steps is not None and result.steps >= tc.max_steps:
                stop = bi + 1 < len(batches)
                if stop:
                    batch_in_epoch = bi + 1
                    pending = [float(x) for x in losses]
                break
        if stop:
            break
        batch_in_epoch = 0
        epoch += 1
        result.epochs = epoch
        result.train_loss.append(_global_mean(float(np.mean([float(x) for x in losses])), info))
        if val_ds is not None and info.is_main and (epoch % tc.val_every_epochs == 0 or epoch == tc.epochs):
            ema.store(params)
            ema.copy_to(params)
            result.val_loss.append((epoch, validation_loss(policy, val_ds, device, tc.seed + 2)))
            ema.restore(params)
        bar.update(1)
        bar.set_postfix(loss=f"{result.train_loss[-1]:.4f}", lr=f"{scheduler.get_last_lr()[0]:.2e}")
        if epoch % tc.checkpoint_every_epochs == 0 and epoch < tc.epochs and info.is_main:
            _save_state(out, config, facts, policy, optimizer, scheduler, ema, noise_gen, result, epoch, 0)
            policy.save_pretrained(out, state_dict=_ema_state_dict(policy, ema, params))  # latest usable policy
        if tc.max_steps is not None and result.steps >= tc.max_steps:
            break
    bar.close()
    wall = time.perf_counter() - t0
    if pending:
        result.partial_loss = _global_mean(float(np.mean(pending)), info)
        result.partial_steps = len(pending)
    if info.is_main:
        _save_state(out, config, facts, policy, optimizer, scheduler, ema, noise_gen, result, epoch, batch_in_epoch,
                    partial=pending)
        ema_weights = _ema_state_dict(policy, ema, params)
        policy.save_pretrained(out, state_dict=ema_weights)
        write_json_atomic(out / "metrics.json", {
            "epochs_completed": result.epochs, "steps": result.steps, "train_loss_per_epoch": result.train_loss,
            "val_loss": [list(x) for x in result.val_loss], "final_train_loss": result.train_loss[-1] if result.train_loss else None,
            "partial_epoch_loss": result.partial_loss, "partial_epoch_steps": result.partial_steps,
            "final_val_loss": result.val_loss[-1][1] if result.val_loss else None, "wall_time_s": wall,
            "samples_per_s": samples / wall if wall > 0 else None, "device": str(device), "world_size": info.world_size,
            "num_parameters": sum(p.numel() for p in params),
        })
        plot_losses(out / "loss.png", result.train_loss, result.val_loss, f"{out.name}: {result.epochs} epochs, {result.steps} steps")
        if previous is not None:
            shutil.rmtree(previous, ignore_errors=True)
    if info.world_size > 1:
        import torch.distributed as dist

        dist.barrier()
    return result


def _global_mean(value: float, info: DistInfo) -> float:
    if info.world_size == 1:
        return value
    import torch.distributed as dist

    t = torch.tensor([value], dtype=torch.float64)
    if dist.get_backend() == "nccl":
        t = t.cuda()
    dist.all_reduce(t)
    return float(t.item()) / info.world_size


def _ema_state_dict(policy: DiffusionPolicy, ema: Any, params: list[torch.nn.Parameter]) -> dict[str, torch.Tensor]:
    ema.store(params)
    ema.copy_to(params)
    weights = {k: v.detach().cpu().clone() for k, v in policy.model.state_dict().items()}
    ema.restore(params)
    return weights


def _versions() -> dict[str, str]:
    import diffusers

    import softact

    return {"softact": softact.__version__, "torch": torch.__version__, "diffusers": diffusers.__version__,
            "python": platform.python_version()}


RESUME_MAY_CHANGE = frozenset({"epochs", "max_steps", "checkpoint_every_epochs", "val_every_epochs", "device"})
"""``train`` fields a resumed run may change: how long it runs (``epochs`` only while the LR schedule
length stays the same, i.e. with ``schedule_steps`` set), how often it checkpoints and validates, and
the device's name (it must still resolve to the checkpoint's device type, CPU or CUDA: the noise
generator's state is per type). Every other field of ``policy``, ``train`` and ``augment`` must equal
the checkpoint's."""


def data_hash(ds: WindowDataset, val_ds: WindowDataset | None, names: Sequence[str] = ()) -> str:
    """SHA-256 of the training and validation windows (observations, actions, window indices) and the episode names."""
    import hashlib

    h = hashlib.sha256()
    for d in (ds, val_ds):
        if d is None:
            h.update(b"none")
            continue
        for arr in (d.obs, d.action, d.index):
            a = np.ascontiguousarray(arr)
            h.update(f"{a.dtype.str}{a.shape}".encode())
            h.update(a.tobytes())
    h.update("\n".join(names).encode())
    return h.hexdigest()


def _save_state(out: Path, config: DiffusionTrainConfig, facts: dict[str, Any], policy: DiffusionPolicy,
                optimizer: torch.optim.Optimizer, scheduler: Any, ema: Any, noise_gen: torch.Generator, result: TrainResult,
                epoch: int, batch_in_epoch: int, partial: Sequence[float] = ()) -> None:
    state = {
        "config": config_to_dict(config), "facts": dict(facts), "epoch": epoch, "batch_in_epoch": batch_in_epoch, "steps": result.steps,
        "model": {k: v.detach().cpu() for k, v in policy.model.state_dict().items()},
        "optimizer": optimizer.state_dict(), "scheduler": scheduler.state_dict(), "ema": ema.state_dict(),
        "noise_gen": noise_gen.get_state(), "train_loss": result.train_loss, "val_loss": result.val_loss,
        "partial_losses": list(partial),
    }
    with staged_directory(out / "checkpoint") as tmp:  # fsyncs every file before the swap
        torch.save(state, tmp / STATE_FILE)
        write_json_atomic(tmp / "train_config.json", {"config": state["config"]})  # what a resume continues with
        policy.save_pretrained(tmp / "raw")
    log.info("checkpoint written at epoch %d (step %d) to %s", epoch, result.steps, out / "checkpoint")


def check_resume(path: Path, saved: DiffusionTrainConfig, config: DiffusionTrainConfig, saved_facts: dict[str, Any] | None,
                 facts: dict[str, Any]) -> None:
    """Refuse a resume whose config or data differ from the checkpoint's.

    Args:
        path: The checkpoint's state file (named in errors).
        saved: The checkpoint's run config.
        config: The run config now.
        saved_facts: The checkpoint's data facts (windows, steps per epoch, schedule length, data
            hash); None for a checkpoint written before they were stored (then not checked).
        facts: The same facts of the data now.

    Raises:
        InputError: Naming the first field that differs and both values.
    """
    from dataclasses import fields

    for group in ("policy", "train", "augment"):
        a, b = getattr(saved, group), getattr(config, group)
        for f in fields(a):
            if group == "train" and f.name in RESUME_MAY_CHANGE:
                continue
            old, new = getattr(a, f.name), getattr(b, f.name)
            if old != new:
                raise InputError(f"--resume: {path}: {group}.{f.name} = {new!r} differs from the checkpoint's {old!r} "
                                 "(resume with the saved config, train_config.json)")
    if saved_facts is None:
        log.warning("--resume: %s predates the stored data facts; the data cannot be checked against it", path)
        return
    for key in ("num_train_windows", "num_val_windows", "steps_per_epoch", "samples_per_epoch", "schedule_steps", "device_type",
                "data_hash"):
        if key in saved_facts and saved_facts[key] != facts[key]:
            hint = {"data_hash": "the training or validation data differ: other files, episodes, augmentation or split",
                    "schedule_steps": "the LR schedule would change length, epochs × steps per epoch; to train longer, "
                                      f"set train.schedule_steps: {saved_facts[key]}",
                    "device_type": "the saved noise-generator state belongs to the checkpoint's device type",
                    }.get(key, "other data, or another DDP world size")
            raise InputError(f"--resume: {path}: {key} = {facts[key]!r} differs from the checkpoint's {saved_facts[key]!r} ({hint})")


def _load_state(out: Path, config: DiffusionTrainConfig, facts: dict[str, Any], policy: DiffusionPolicy,
                optimizer: torch.optim.Optimizer, scheduler: Any, ema: Any, noise_gen: torch.Generator, result: TrainResult,
                device: torch.device) -> tuple[int, int, list[float]]:
    path = out / "checkpoint" / STATE_FILE  # train() has run recover_staged on rank 0
    if not path.is_file():
        raise InputError(f"--resume: no checkpoint at {path}")
    state = torch.load(path, map_location="cpu", weights_only=True)
    saved = config_from_dict(DiffusionTrainConfig, state["config"], source=str(path))
    check_resume(path, saved, config, state.get("facts"), facts)
    # The normaliser the checkpoint was trained with (not one refitted to the data now).
    saved_norm = MinMaxNormalizer.load(out / "checkpoint" / "raw")
    try:
        policy.normalizer.load_state_dict(saved_norm.state_dict())
    except RuntimeError as exc:
        raise InputError(f"--resume: {out / 'checkpoint' / 'raw'}: normaliser does not fit the policy ({exc})") from exc
    policy.model.load_state_dict(state["model"])
    optimizer.load_state_dict(state["optimizer"])
    scheduler.load_state_dict(state["scheduler"])
    ema.load_state_dict(state["ema"])
    ema.to(device)
    noise_gen.set_state(state["noise_gen"])
    result.steps = int(state["steps"])
    result.epochs = int(state["epoch"])
    result.train_loss = list(state["train_loss"])
    result.val_loss = [tuple(x) for x in state["val_loss"]]
    log.info("resuming from %s at epoch %d, step %d", path, state["epoch"], state["steps"])
    return int(state["epoch"]), int(state["batch_in_epoch"]), [float(x) for x in state["partial_losses"]]
