"""Closed-loop evaluation of a policy (or a baseline) on a soft-hand model, receding horizon.

The loop talks to a :class:`HandPlant` (execute an actuation command, report the fingertips).
:class:`QuasiStaticPlant` wraps any :class:`~softact.hands.base.SoftHandModel` (the hand settles
to its static equilibrium each frame); a simulator-backed plant with the same two methods slots in.

Per frame ``t`` of a reference episode: the observation is built exactly as in training (the
hand's current actuation state and fingertips, the episode's EE pose and object pose of frame
``t``), the controller returns a command, the plant executes it, and the reached fingertips are
compared with the episode's ``fingertip_reference`` and ``fingertip_target``.

Controllers: the diffusion policy (predict ``H`` = 16, execute ``Ta`` = 8, via ``select_action``),
``replay`` (the retargeted actuation, open loop) and ``kinematic`` (the kinematic retargeting
baseline, :func:`softact.retarget.retarget` with ``method="kinematic"`` on the source demo,
replayed open loop).

Task success (quasi-static model): during the hold phase, at least ``success_fraction`` of the
frames have every *loaded* robot finger (one whose human finger carries contact load in Stage 1;
all fingers if the file has no loads) no more than ``success_tolerance`` farther from its contact
target (``fingertip_target``) than the retargeted trajectory itself was (the refined targets can
lie inside the object or outside the workspace, where no command reaches them; open-loop replay
on the same model therefore succeeds by construction, and the kinematic baseline is judged
against the force-aware targets). ``absolute_on_target_fraction`` (within the tolerance of the
target itself) is reported beside it. The hold phase is the span from the first to the last contact frame of
the source demo (found by :func:`~softact.policy.data.resolve_demo`: as recorded from the working
directory, then relative to the episode file's folder and its parents, then the softact checkout;
a named demo found nowhere is an error), or the whole episode when the episode names no demo or
the demo's frames differ from the episode's (recorded per episode as ``hold_source``). No forces or object motion are simulated by this model, so success
here means "the fingertips are where the retargeted grasp puts them", not "the object is held".
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from softact.config import require
from softact.errors import InputError
from softact.hands.base import SoftHandModel
from softact.policy.data import Episode, pose_features, resolve_demo

log = logging.getLogger(__name__)


@dataclass(kw_only=True, frozen=True)
class EvalConfig:
    """Settings of one evaluation run."""

    episodes: int = 10
    """Rollouts; reference episodes are cycled, each rollout with its own seed."""
    seed: int = 0
    """Seed of the initial-state noise and the diffusion sampling."""
    init_noise: float = 0.002
    """Half-range of the uniform noise on the initial actuation (around the reference's first command), N·m."""
    success_tolerance: float = 0.005
    """How much farther from its contact target than the retargeted trajectory itself a loaded finger
    may be and still count as on target, m (the per-finger threshold is ``retargeted_miss + success_tolerance``)."""
    success_fraction: float = 0.9
    """Fraction of hold-phase frames that must be on target for a success."""
    sampler: str | None = None
    """Override the policy's inference sampler ('ddpm' or 'ddim'); None keeps the checkpoint's.
    :func:`evaluate` switches the policy to it (and leaves it switched); ignored by the baselines."""
    inference_steps: int | None = None
    """Override the number of denoising steps (None: the checkpoint's ``num_inference_steps``)."""

    def __post_init__(self) -> None:
        require(self.episodes >= 1, "episodes", f"must be >= 1, got {self.episodes}")
        require(self.init_noise >= 0, "init_noise", f"must be >= 0 N·m, got {self.init_noise}")
        require(self.success_tolerance > 0, "success_tolerance", f"must be > 0 m, got {self.success_tolerance}")
        require(0 < self.success_fraction <= 1, "success_fraction", f"must be in (0, 1], got {self.success_fraction}")
        require(self.sampler in (None, "ddpm", "ddim"), "sampler", f"expected 'ddpm' or 'ddim', got {self.sampler!r}")
        require(self.inference_steps is None or self.inference_steps >= 1, "inference_steps", f"must be >= 1, got {self.inference_steps}")


class HandPlant(Protocol):
    """A (batched) hand that executes actuation commands: what the evaluation loop drives."""

    hand: SoftHandModel

    def reset(self, actuation: np.ndarray) -> np.ndarray:
        """Start ``B`` hands at ``actuation (B, N_f, A)``; return fingertips ``(B, N_f, 3)``, m."""
        ...

    def step(self, actuation: np.ndarray) -> np.ndarray:
        """Execute one frame's command ``(B, N_f, A)``; return the fingertips ``(B, N_f, 3)``, m."""
        ...


class QuasiStaticPlant:
    """A batch of hands that settle to static equilibrium every frame (commands clipped to the limits)."""

    def __init__(self, hand: SoftHandModel) -> None:
        self.hand = hand
        self.lower, self.upper = hand.actuation_limits()
        self.actuation: np.ndarray | None = None

    def reset(self, actuation: np.ndarray) -> np.ndarray:
        """Set the state; return fingertips."""
        return self.step(actuation)

    def step(self, actuation: np.ndarray) -> np.ndarray:
        """Clip, apply, settle; return fingertips."""
        self.actuation = np.clip(np.asarray(actuation, dtype=float), self.lower, self.upper)
        return self.hand.fingertip_positions(self.actuation)


class Controller(Protocol):
    """Maps the batch of current observations to commands, one frame at a time."""

    name: str

    def reset(self, episodes: Sequence[Episode], seeds: Sequence[int]) -> None:
        """Start new rollouts of ``episodes`` (one per batch row), row ``i`` seeded with ``seeds[i]``."""
        ...

    def act(self, t: int, obs: np.ndarray) -> np.ndarray:
        """Commands ``(B, N_f, A)`` for frame ``t`` from observations ``(B, Do)``."""
        ...


class PolicyController:
    """The diffusion policy, receding horizon through :meth:`DiffusionPolicy.select_action`."""

    def __init__(self, policy: Any) -> None:
        self.policy = policy
        self.name = "policy"
        self.generators: list[Any] = []

    def reset(self, episodes: Sequence[Episode], seeds: Sequence[int]) -> None:
        """Clear the policy queues; one diffusion-noise generator per batch row, seeded with its rollout's seed.

        Each row draws its initial and DDPM step noise from its own generator, so a rollout's
        actions do not depend on which other rollouts share its batch (nor on the batch size).
        """
        import torch

        if len(seeds) != len(episodes):
            raise InputError(f"reset: {len(seeds)} seeds for {len(episodes)} rollouts")
        self.policy.reset()
        self.generators = [torch.Generator(device=self.policy.device).manual_seed(int(s)) for s in seeds]

    def use_sampler(self, kind: str | None, steps: int | None) -> None:
        """Sample with ``kind`` ('ddpm'/'ddim'; None: the checkpoint's) and ``steps`` (None: the checkpoint's).

        Nothing changes when the policy already samples so (a fast sampler set up by the caller is
        kept); otherwise the policy is switched, with the options of its last ``set_sampler`` call.
        """
        model = self.policy.model
        want = (kind or self.policy.config.inference_scheduler, steps or self.policy.config.inference_steps)
        if model.sampler_spec != want:
            log.info("evaluation: switching the policy's sampler from %s-%d to %s-%d", *model.sampler_spec, *want)
            self.policy.set_sampler(*want, **model.sampler_options)

    def act(self, t: int, obs: np.ndarray) -> np.ndarray:
        """One queued (or freshly predicted) action per batch row."""
        a = self.policy.select_action(obs, generator=self.generators).cpu().numpy().astype(np.float64)
        return a.reshape(a.shape[0], *self.policy.action_shape)


class ReplayController:
    """Open-loop replay of a per-episode actuation trajectory.

    Args:
        name: Label in reports ('replay', 'kinematic').
        trajectory_of: Maps a reference episode to its ``(T, N_f, A)`` command trajectory
            (default: the episode's retargeted actuation); computed once per episode.
    """

    def __init__(self, name: str = "replay", trajectory_of: Callable[[Episode], np.ndarray] | None = None) -> None:
        self.name = name
        self.trajectory_of = trajectory_of or (lambda ep: ep.actuation)
        self._cache: dict[int, np.ndarray] = {}
        self.trajs: list[np.ndarray] = []

    def reset(self, episodes: Sequence[Episode], seeds: Sequence[int]) -> None:
        """Look up (or compute) each episode's trajectory (open loop: the seeds are not used)."""
        for ep in episodes:
            if id(ep) not in self._cache:
                self._cache[id(ep)] = self.trajectory_of(ep)
        self.trajs = [self._cache[id(ep)] for ep in episodes]

    def act(self, t: int, obs: np.ndarray) -> np.ndarray:
        """Frame ``t`` of each trajectory (its last frame past the end)."""
        return np.stack([tr[min(t, len(tr) - 1)] for tr in self.trajs])


def physical_hand(ep: Episode, hand: SoftHandModel) -> SoftHandModel:
    """The hand a retargeting run starts from, given the hand an episode file describes.

    A ``softact-retarget/1`` file describes the *tracking* hand (a spine hand's ``tip_offset``
    shortened by the pad radius it records under ``hand.pad_radius``, so that rebuilding it
    reproduces ``fingertip_actual``); retargeting again needs the physical hand, whose tip lies the
    pad radius farther out. Any other hand, or a file without a pad, is returned unchanged.
    """
    import dataclasses

    from softact.hands.spine import QuasiStaticSpineHand

    pad = float((ep.hand or {}).get("pad_radius", 0.0) or 0.0)
    if pad <= 0 or not isinstance(hand, QuasiStaticSpineHand):
        return hand
    return QuasiStaticSpineHand(dataclasses.replace(hand.config, tip_offset=hand.config.tip_offset + pad))


def kinematic_trajectory(ep: Episode, hand: SoftHandModel) -> np.ndarray:
    """Actuation of the kinematic retargeting baseline for the episode's source demo, ``(T, N_f, A)``.

    Raises:
        InputError: The episode names no demo, or one that cannot be found
            (:func:`~softact.policy.data.resolve_demo`), or its frames differ from the episode's.
    """
    from softact.config import config_from_dict
    from softact.demo import load_demo
    from softact.retarget import RetargetConfig, retarget

    path = resolve_demo(ep)
    if path is None:
        raise InputError(f"{ep.name}: key 'demo': --baseline kinematic needs the source demo, the episode names none")
    cfg_dict = dict(ep.retarget_config or {})
    cfg_dict["method"] = "kinematic"
    cfg = config_from_dict(RetargetConfig, cfg_dict, source=f"{ep.name}: key 'config'")
    result = retarget(load_demo(path), physical_hand(ep, hand), cfg, demo_path=ep.demo)
    if result.actuation.shape != ep.actuation.shape:
        raise InputError(f"{ep.name}: kinematic baseline gave {result.actuation.shape}, the episode has {ep.actuation.shape}")
    return result.actuation


def check_policy_fps(metadata: dict[str, Any], episodes: Sequence[Episode]) -> None:
    """Refuse reference episodes of another frame rate than the policy was trained at.

    A policy's actions are one per frame (its horizon, ``Ta`` and the demo speeds it learned are in
    frames), so rolling it out against episodes of another ``fps`` compares motions at another speed.

    Args:
        metadata: The policy's metadata (``config.json`` key ``metadata``); without ``fps`` nothing is checked.
        episodes: Reference episodes.

    Raises:
        InputError: Naming the episode file, the key 'fps' and both frame rates.
    """
    fps = metadata.get("fps")
    if fps is None:
        return
    for ep in episodes:
        if not np.isclose(ep.fps, float(fps), rtol=1e-9, atol=0.0):
            raise InputError(f"{ep.source_file or ep.name}: key 'fps': {ep.fps:g} 1/s, but the policy was trained at {float(fps):g} 1/s "
                             "(its config.json metadata.fps); evaluate it on episodes of its frame rate")


def episodes_on_plant(episodes: Sequence[Episode], hand: SoftHandModel, hand_desc: dict[str, Any] | None, *,
                      owner: str) -> tuple[list[Episode], list[str]]:
    """The reference episodes with their success threshold taken on the plant's hand.

    The threshold (:func:`retargeted_miss`) compares an episode's ``fingertip_actual`` (where the
    retargeted commands put the fingertips on the hand the episode was retargeted for) with its
    targets. When the plant is another hand (``hand_desc``, the policy's hand, differs from the
    episode's ``hand``: e.g. an augmented copy retargeted for a perturbed hand), those commands
    reach elsewhere on it. Such an episode is logged (warning, both descriptions) and replaced by a
    copy whose ``fingertip_actual`` is where ``hand`` puts the (clipped) retargeted commands: the
    threshold is then the retargeted trajectory's own miss on the plant actually used, and
    open-loop replay still succeeds by construction. Episodes of the same description, or without
    one, are returned as they are.

    Args:
        episodes: Reference episodes.
        hand: The plant's hand model.
        hand_desc: The description ``hand`` was built from (``hand`` JSON); None: nothing is compared.
        owner: Who the plant's hand belongs to, for the log ('the policy', 'the first episode').

    Returns:
        The episodes (copies where adjusted) and the names of the adjusted ones.
    """
    import dataclasses

    out, adjusted = [], []
    lower, upper = hand.actuation_limits()
    for ep in episodes:
        if hand_desc is None or ep.hand is None or dict(ep.hand) == dict(hand_desc):
            out.append(ep)
            continue
        log.warning("%s: key 'hand' %s differs from %s's %s; the plant is %s's hand, so this episode's success threshold "
                    "is the retargeted commands' miss on that hand", ep.source_file or ep.name, json.dumps(ep.hand, sort_keys=True),
                    owner, json.dumps(hand_desc, sort_keys=True), owner)
        tips = hand.fingertip_positions(np.clip(ep.actuation, lower, upper))
        out.append(dataclasses.replace(ep, fingertip_actual=np.asarray(tips, dtype=np.float64)))
        adjusted.append(ep.name)
    return out, adjusted


def frame_observations(layout: Sequence[tuple[str, int]], actuation: np.ndarray, tips: np.ndarray,
                       ee_pose: np.ndarray, object_pose: np.ndarray | None) -> np.ndarray:
    """Observation rows ``(B, Do)`` from the hand state ``(B, N_f, A)``, ``(B, N_f, 3)`` and poses ``(B, 7)``
    (position + quaternion; observed as :func:`~softact.policy.data.pose_features`).

    Raises:
        InputError: An unknown feature in ``layout``, a feature whose width differs from the
            layout's, or ``object_pose`` observed without one (as :func:`~softact.policy.data.episode_observations`).
    """
    b = actuation.shape[0]
    parts = []
    for name, dim in layout:
        if name == "actuation":
            x = actuation.reshape(b, -1)
        elif name == "fingertip_actual":
            x = tips.reshape(b, -1)
        elif name == "ee_pose":
            x = pose_features(ee_pose)
        elif name == "object_pose":
            if object_pose is None:
                raise InputError("object_pose: the policy observes the object pose but the evaluation episode has none")
            x = pose_features(object_pose)
        else:
            raise InputError(f"obs_features: unknown feature {name!r} in the observation layout")
        if x.shape[1] != dim:
            raise InputError(f"observation layout: feature '{name}' has {x.shape[1]} values per frame, the policy expects {dim}")
        parts.append(x)
    return np.concatenate(parts, axis=1)


def hold_phase(ep: Episode) -> tuple[np.ndarray, str]:
    """Boolean hold-phase mask ``(T,)`` and where it came from ('demo contacts' or 'whole episode').

    The source demo is found by :func:`~softact.policy.data.resolve_demo` (as recorded, i.e. from
    the working directory, then beside the episode file and in its parent folders, then in the
    softact checkout), so the verdict does not depend on where the evaluation runs. 'whole
    episode' means the episode names no demo, the demo has no contact, or its frame count differs
    from the episode's (e.g. a time-resampled augmented copy; logged).

    Raises:
        InputError: The episode names a demo that cannot be found (:func:`~softact.policy.data.resolve_demo`).
    """
    mask = np.ones(ep.num_frames, dtype=bool)
    path = resolve_demo(ep)
    if path is not None:
        from softact.demo import load_demo

        demo = load_demo(path)
        if demo.contact_frame.size and demo.num_frames == ep.num_frames:
            mask[:] = False
            mask[demo.contact_frame.min() : demo.contact_frame.max() + 1] = True
            return mask, "demo contacts"
        if demo.num_frames != ep.num_frames:
            log.warning("%s: source demo %s has %d frames, the episode %d: hold phase = the whole episode",
                        ep.source_file or ep.name, path, demo.num_frames, ep.num_frames)
    return mask, "whole episode"


def loaded_fingers(ep: Episode) -> np.ndarray:
    """Robot fingers whose human finger carries Stage-1 load (all when unknown), int indices."""
    if ep.finger_loads is None or ep.finger_mapping is None or not np.any(ep.finger_loads > 0):
        return np.arange(ep.num_fingers)
    return np.flatnonzero(ep.finger_loads[ep.finger_mapping] > 0)


def retargeted_miss(ep: Episode) -> np.ndarray:
    """How far the retargeted trajectory itself stays from its contact targets, ``(T, N_f)``, m.

    ``‖fingertip_actual − fingertip_target‖`` per frame and finger. A rollout's frame is on target
    when every loaded finger is within this miss plus ``success_tolerance`` of its target (see the
    module docstring), so ``retargeted_miss(ep) + tolerance`` is the per-finger success threshold.
    """
    return np.linalg.norm(ep.fingertip_actual - ep.fingertip_target, axis=-1)


@dataclass
class Rollout:
    """One evaluated rollout."""

    episode: Episode
    actuation: np.ndarray
    """``(T, N_f, A)`` executed (clipped) commands, N·m."""
    fingertips: np.ndarray
    """``(T, N_f, 3)`` reached fingertips, m."""
    seed: int

    def metrics(self, cfg: EvalConfig) -> dict[str, Any]:
        """RMSE against reference and target (m), per finger, and task success."""
        ep = self.episode
        err_ref = np.linalg.norm(self.fingertips - ep.fingertip_reference, axis=-1)  # (T, N_f)
        err_tgt = np.linalg.norm(self.fingertips - ep.fingertip_target, axis=-1)
        hold, source = hold_phase(ep)
        fingers = loaded_fingers(ep)
        # The retargeted solution itself misses targets the hand cannot reach (e.g. inside the object):
        # a frame is on target when every loaded finger is no more than the tolerance farther from
        # its target than the retargeted trajectory was.
        achievable = retargeted_miss(ep)
        on_target = np.all(err_tgt[:, fingers] - achievable[:, fingers] <= cfg.success_tolerance, axis=1)
        frac = float(on_target[hold].mean())
        absolute = np.all(err_tgt[:, fingers] <= cfg.success_tolerance, axis=1)
        return {
            "episode": ep.name, "task": ep.task, "seed": self.seed, "frames": ep.num_frames,
            "rmse_reference": float(np.sqrt(np.mean(err_ref**2))), "rmse_target": float(np.sqrt(np.mean(err_tgt**2))),
            "rmse_reference_per_finger": np.sqrt(np.mean(err_ref**2, axis=0)).tolist(),
            "hold_source": source, "hold_frames": int(hold.sum()), "loaded_fingers": fingers.tolist(),
            "on_target_fraction": frac, "success": bool(frac >= cfg.success_fraction),
            "absolute_on_target_fraction": float(absolute[hold].mean()),
        }


def rollout(controller: Controller, plant: HandPlant, episodes: Sequence[Episode], layout: Sequence[tuple[str, int]],
            seeds: Sequence[int], init_noise: float) -> list[Rollout]:
    """Run ``len(episodes)`` rollouts as one batch (each to its own length)."""
    rngs = [np.random.default_rng(s) for s in seeds]
    start = np.stack([ep.actuation[0] + r.uniform(-init_noise, init_noise, ep.actuation[0].shape) for ep, r in zip(episodes, rngs)])
    state = plant.reset(start)
    act_state = np.clip(start, *plant.hand.actuation_limits())
    tmax = max(ep.num_frames for ep in episodes)
    b = len(episodes)
    nf, a = act_state.shape[1:]
    acts, tips = np.zeros((b, tmax, nf, a)), np.zeros((b, tmax, nf, 3))
    controller.reset(episodes, [int(s) for s in seeds])
    has_obj = all(ep.object_pose is not None for ep in episodes)
    for t in range(tmax):
        idx = [min(t, ep.num_frames - 1) for ep in episodes]
        ee = np.stack([ep.ee_pose[i] for ep, i in zip(episodes, idx)])
        obj = np.stack([ep.object_pose[i] for ep, i in zip(episodes, idx)]) if has_obj else None  # type: ignore[index]
        obs = frame_observations(layout, act_state, state, ee, obj)
        cmd = controller.act(t, obs)
        state = plant.step(cmd)
        act_state = np.clip(cmd, *plant.hand.actuation_limits())
        acts[:, t], tips[:, t] = act_state, state
    return [Rollout(ep, acts[i, : ep.num_frames], tips[i, : ep.num_frames], int(s)) for i, (ep, s) in enumerate(zip(episodes, seeds))]


def summarize(per_episode: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, mean and sample variance / standard deviation (ddof 1) of the RMSEs over rollouts, m and m².

    With a single rollout the sample variance is undefined: ``rmse_*_var`` and ``rmse_reference_std``
    are None (``null`` in ``metrics.json``, which stays valid JSON), not 0.
    """
    r = np.array([m["rmse_reference"] for m in per_episode])
    g = np.array([m["rmse_target"] for m in per_episode])

    def spread(x: np.ndarray, fn: Callable[..., Any]) -> float | None:
        return float(fn(x, ddof=1)) if len(x) > 1 else None

    return {
        "rollouts": len(per_episode), "success_rate": float(np.mean([m["success"] for m in per_episode])),
        "rmse_reference_mean": float(r.mean()), "rmse_reference_var": spread(r, np.var), "rmse_reference_std": spread(r, np.std),
        "rmse_target_mean": float(g.mean()), "rmse_target_var": spread(g, np.var),
        "on_target_fraction_mean": float(np.mean([m["on_target_fraction"] for m in per_episode])),
    }


def evaluate(controller: Controller, plant: HandPlant, episodes: Sequence[Episode], layout: Sequence[tuple[str, int]],
             cfg: EvalConfig, batch_size: int = 64) -> tuple[list[Rollout], dict[str, Any]]:
    """Run ``cfg.episodes`` rollouts cycling through ``episodes``; return them and the metrics.

    ``cfg.sampler`` / ``cfg.inference_steps``, when set, switch a policy controller's sampler first
    (:meth:`PolicyController.use_sampler`).

    Raises:
        InputError: No episodes, an episode of another hand layout than the plant's, or (with a
            policy controller) of another frame rate than the policy's (:func:`check_policy_fps`).
    """
    if not episodes:
        raise InputError("evaluation: no reference episodes (pass --data or --task matching the policy's episodes)")
    policy = getattr(controller, "policy", None)
    if policy is not None:
        check_policy_fps(getattr(policy, "metadata", {}) or {}, episodes)
    h = plant.hand
    for ep in episodes:
        if (ep.num_fingers, ep.actuation_dim) != (h.num_fingers, h.actuation_dim):
            raise InputError(f"{ep.name}: key 'actuation': (N_f, A) = {(ep.num_fingers, ep.actuation_dim)} does not match the hand's {(h.num_fingers, h.actuation_dim)}")
    if cfg.sampler is not None or cfg.inference_steps is not None:
        use_sampler = getattr(controller, "use_sampler", None)
        if use_sampler is None:
            log.warning("evaluation: EvalConfig.sampler/inference_steps ignored, controller %r has no diffusion sampler", controller.name)
        else:
            use_sampler(cfg.sampler, cfg.inference_steps)
    chosen = [episodes[i % len(episodes)] for i in range(cfg.episodes)]
    seeds = [cfg.seed + i for i in range(cfg.episodes)]
    rollouts: list[Rollout] = []
    from tqdm import tqdm

    for start in tqdm(range(0, len(chosen), batch_size), desc=f"eval {controller.name}", unit="batch", disable=len(chosen) <= batch_size):
        rollouts += rollout(controller, plant, chosen[start : start + batch_size], layout, seeds[start : start + batch_size], cfg.init_noise)
    per = [r.metrics(cfg) for r in rollouts]
    return rollouts, {"controller": controller.name, "summary": summarize(per), "per_episode": per}


def write_report(out: Path, rollouts: Sequence[Rollout], metrics: dict[str, Any], cfg: EvalConfig, extra: dict[str, Any],
                 animate: bool = True) -> None:
    """``metrics.json``, ``eval_config.json``, ``tracking.png``, ``rmse.png``, ``fingertips.png`` and ``rollout.gif``."""
    from softact.config import config_to_dict
    from softact.fileio import write_json_atomic
    from softact.policy import plots

    write_json_atomic(out / "eval_config.json", {"eval": config_to_dict(cfg), **extra})
    write_json_atomic(out / "metrics.json", metrics)
    plots.plot_tracking_errors(out / "tracking.png", rollouts, cfg.success_tolerance, metrics["controller"],
                               per_episode=metrics["per_episode"], success_fraction=cfg.success_fraction)
    plots.plot_rmse(out / "rmse.png", metrics["per_episode"], metrics["controller"])
    plots.plot_fingertips(out / "fingertips.png", rollouts[0], metrics["controller"])
    if animate:
        plots.animate_rollout(out / "rollout.gif", rollouts[0], metrics["controller"])
    log.info("evaluation written to %s: %s", out, json.dumps(metrics["summary"]))
