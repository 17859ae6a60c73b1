"""Library side of ``softact train-diffusion`` and ``softact eval``: the command modules parse and print the lines returned here."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from softact.config import config_to_dict, load_config
from softact.errors import InputError
from softact.hands.base import SoftHandModel
from softact.policy.config import DiffusionTrainConfig
from softact.policy.data import Episode, expand_data_paths, load_episode

log = logging.getLogger(__name__)


def hand_from_description(desc: dict[str, Any] | None, kind: str = "quasi-static") -> SoftHandModel:
    """The hand an episode or policy was made for (``hand`` JSON: SpineHandConfig fields + ``model``).

    Args:
        desc: Hand description; None gives the default spine hand.
        kind: 'quasi-static' (:class:`QuasiStaticSpineHand`) or 'sim' (the Newton simulator, when installed).

    Raises:
        InputError: An unknown hand model or field, or an unavailable simulator.
    """
    from softact.config import config_from_dict
    from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig

    desc = dict(desc or {})
    model = desc.pop("model", "QuasiStaticSpineHand")
    fields = {f.name for f in dataclasses.fields(SpineHandConfig)}
    if model not in ("QuasiStaticSpineHand", "SimSoftHand") and not fields >= set(desc) - {"actuation_dim"}:
        raise InputError(f"hand: model {model!r} is not a spine hand; cannot rebuild it for evaluation")
    cfg = config_from_dict(SpineHandConfig, {k: v for k, v in desc.items() if k in fields}, source="hand")
    if kind == "quasi-static":
        return QuasiStaticSpineHand(cfg)
    if kind == "sim":
        try:
            from softact.sim.hand_model import SimSoftHand  # heavy: warp, newton
        except ImportError as exc:
            raise InputError(f"--hand sim: the Newton simulator backend is not available ({exc})") from exc
        return SimSoftHand(sim_hand_config(cfg))
    raise InputError(f"--hand: expected 'quasi-static' or 'sim', got {kind!r}")


def sim_hand_config(cfg: Any) -> Any:
    """The FEM hand (``softact.sim.config.HandSimConfig``) standing in for a quasi-static spine hand in evaluation.

    Same finger count, base radius, spine geometry, joint stiffness and torque limits as the
    :class:`~softact.hands.spine.SpineHandConfig` ``cfg``, and **no gravity**: the quasi-static
    model the policy is trained on has none, and the evaluation plant does not pass the episode's
    EE pose to the simulator, so gravity along world −z with the EE fixed upright would bend the
    fingers in a direction that has nothing to do with the episode. What still differs from the
    quasi-static model: the soft body's own elasticity (the FEM finger is stiffer than a spine of
    the same joint stiffness, see ``softact validate-sim stiffness``) and the absence of the
    objects and contacts.
    """
    from softact.sim.config import FingerConfig, HandSimConfig

    finger = FingerConfig(num_capsules=cfg.num_capsules, capsule_length=cfg.capsule_length, tip_offset=cfg.tip_offset,
                          joint_stiffness=cfg.joint_stiffness, torque_limit=cfg.torque_limit)
    return HandSimConfig(num_fingers=cfg.num_fingers, base_radius=cfg.base_radius, finger=finger, gravity=(0.0, 0.0, 0.0))


def load_episodes(paths: Sequence[str | Path]) -> tuple[list[Path], list[Episode]]:
    """Expand folders and read every ``softact-retarget/1`` file."""
    files = expand_data_paths(paths)
    return files, [load_episode(f) for f in files]


def run_train(*, data: Sequence[str], out: str, config: str | None, overrides: Sequence[str], resume: bool,
              overwrite: bool = False) -> list[str]:
    """Load the config and data, augment, train.

    With ``resume`` and no ``config``, the run config is the one stored in the checkpoint
    (:func:`softact.policy.train.saved_run_config`), with ``overrides`` applied on top.

    Returns:
        The lines ``softact train-diffusion`` prints: steps and losses, where the policy went.

    Raises:
        InputError: Among others, an ``out`` that already holds a policy or checkpoint while
            neither ``resume`` nor ``overwrite`` is set (checked before the data are read).
    """
    from softact.policy.augment import augment_episodes
    from softact.policy.train import check_run_dir, saved_run_config, train

    run_dir = Path(out)
    check_run_dir(run_dir, resume=resume, overwrite=overwrite)
    saved = saved_run_config(run_dir) if resume and config is None else None
    if saved is not None:
        from softact.config import config_from_dict, merge_values, parse_overrides

        cfg = config_from_dict(DiffusionTrainConfig, merge_values(saved[0], parse_overrides(overrides)), source=saved[1])
    else:
        cfg = load_config(DiffusionTrainConfig, config, overrides)
    files, episodes = load_episodes(data)
    extra = augment_episodes(episodes, cfg.augment)
    log.info("%d episodes from %d files (+%d augmented)", len(episodes), len(files), len(extra))
    result = train(cfg, episodes + extra, run_dir, resume=resume, overwrite=overwrite, data_files=[str(f) for f in files])
    losses = [f"final epoch loss {result.train_loss[-1]:.4f}"] if result.train_loss else []
    if result.partial_loss is not None:
        losses.append(f"loss {result.partial_loss:.4f} over the {result.partial_steps} steps of the epoch max_steps cut short")
    lines = [f"trained {result.epochs} epochs ({result.steps} steps); " + ("; ".join(losses) or "no loss recorded")]
    if result.val_loss:
        lines.append(f"validation loss (EMA) {result.val_loss[-1][1]:.4f} at epoch {result.val_loss[-1][0]}")
    lines.append(f"wrote {run_dir} (config.json, model.safetensors, normalizer.safetensors, metrics.json, loss.png)")
    return lines


def _policy_episodes(policy: Any, policy_dir: Path) -> list[Path]:
    """Reference episode files recorded with the policy: validation ones first, else training ones."""
    meta = policy.metadata
    for key in ("val_episodes", "train_episodes"):
        found = []
        for name in meta.get(key, []):
            for cand in (Path(name), policy_dir / Path(name).name, policy_dir / "episodes" / Path(name).name):
                if "#" not in name and cand.is_file():
                    found.append(cand)
                    break
        if found:
            return found
    return []


def run_eval(*, policy_dir: str | None, data: Sequence[str], task: str | None, episodes: int, out: str | None,
             baseline: str | None, sampler: str | None, steps: int | None, seed: int, hand_kind: str,
             tolerance: float, device: str, animate: bool, fast_sampler: str | None = None) -> list[str]:
    """Evaluate a policy or a baseline; write metrics, config and plots.

    The plant is the policy's hand (a baseline's: the first episode's) for every rollout. Episodes
    of another frame rate than the policy's are refused; an episode of another hand description is
    logged and judged against its retargeted commands' miss on the plant's hand
    (:func:`~softact.policy.evaluate.episodes_on_plant`; ``threshold_from`` in each rollout's metrics).

    Returns:
        The lines ``softact eval`` prints: the summary and where it was written.
    """
    from softact.policy.evaluate import (
        EvalConfig, PolicyController, QuasiStaticPlant, ReplayController, check_policy_fps, episodes_on_plant, evaluate,
        kinematic_trajectory, write_report,
    )
    from softact.policy.data import resolve_features

    if policy_dir is None and baseline is None:
        raise InputError("--policy: needed unless --baseline replay|kinematic is given")
    cfg = EvalConfig(episodes=episodes, seed=seed, success_tolerance=tolerance, sampler=sampler, inference_steps=steps)
    policy = None
    if policy_dir is not None:
        from softact.policy.policy import DiffusionPolicy
        from softact.policy.train import resolve_device

        policy = DiffusionPolicy.from_pretrained(policy_dir, device=resolve_device(device))
        if sampler or steps or fast_sampler:
            policy.set_sampler(sampler or policy.config.inference_scheduler, steps, fast=fast_sampler is not None,
                               layout=fast_sampler or "conv")
    if data:
        files, eps = load_episodes(data)
    else:
        if policy is None:
            raise InputError("--data: needed for a baseline without --policy")
        files = _policy_episodes(policy, Path(policy_dir))  # type: ignore[arg-type]
        if not files:
            raise InputError(f"--data: the policy at {policy_dir} records no readable episode files; pass --data FILES")
        eps = [load_episode(f) for f in files]
    if task:
        eps = [e for e in eps if e.task == task]
        if not eps:
            raise InputError(f"--task {task!r}: no episode has this task")
    if policy is not None:
        check_policy_fps(policy.metadata, eps)
    hand_desc = policy.metadata.get("hand") if policy is not None else eps[0].hand
    hand = hand_from_description(hand_desc, hand_kind)
    eps, adjusted = episodes_on_plant(eps, hand, hand_desc, owner="the policy" if policy is not None else "the first episode")
    plant = QuasiStaticPlant(hand)
    if baseline is None:
        controller: Any = PolicyController(policy)
        layout = policy.obs_layout  # type: ignore[union-attr]
    elif baseline == "replay":
        controller = ReplayController("replay")
        layout = resolve_features(("actuation",), eps)
    elif baseline == "kinematic":
        controller = ReplayController("kinematic", lambda ep: kinematic_trajectory(ep, hand))
        layout = resolve_features(("actuation",), eps)
    else:
        raise InputError(f"--baseline: expected 'replay' or 'kinematic', got {baseline!r}")
    rollouts, metrics = evaluate(controller, plant, eps, layout, cfg)
    for m in metrics["per_episode"]:
        m["threshold_from"] = "plant replay" if m["episode"] in adjusted else "episode"
    name = Path(policy_dir).name if policy_dir else "baseline"
    out_dir = Path(out) if out else Path("eval") / (f"{name}-{baseline}" if baseline else name)
    extra = {"policy": policy_dir, "baseline": baseline, "data_files": [str(f) for f in files], "task": task,
             "hand": hand_kind, "hand_config": config_to_dict(getattr(hand, "config", None)) if hasattr(hand, "config") else None,
             "sampler": None if policy is None else {"kind": type(policy.model.sampler).__name__, "steps": len(policy.model.sampler.timesteps)}}
    write_report(out_dir, rollouts, metrics, cfg, extra, animate=animate)
    return [*summary_lines(metrics, cfg), f"wrote {out_dir}"]


def summary_lines(metrics: dict[str, Any], cfg: Any) -> list[str]:
    """The printed evaluation summary, saying what each RMSE is measured against.

    Args:
        metrics: :func:`softact.policy.evaluate.evaluate`'s metrics.
        cfg: The :class:`~softact.policy.evaluate.EvalConfig` used (tolerance, success fraction).
    """
    s = metrics["summary"]
    var = s["rmse_reference_var"]
    var_text = f"variance {1e6 * var:.3f} mm², ddof 1" if var is not None else "variance n/a with 1 rollout"
    return [
        f"{metrics['controller']}: {s['rollouts']} rollout{'s' if s['rollouts'] != 1 else ''}, success {s['success_rate']:.0%} (on target: every loaded finger "
        f"at most {1e3 * cfg.success_tolerance:.1f} mm farther from its contact target than the retargeted trajectory, "
        f"on >= {cfg.success_fraction:.0%} of hold frames)",
        f"  fingertip RMSE vs demo reference (fingertip_reference: mapped human fingertips, before Stage 2 refinement): "
        f"{1e3 * s['rmse_reference_mean']:.2f} mm ({var_text})",
        f"  fingertip RMSE vs contact target (fingertip_target: Stage 2 refined targets that were tracked): "
        f"{1e3 * s['rmse_target_mean']:.2f} mm",
    ]
