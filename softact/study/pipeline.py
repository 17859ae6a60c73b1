"""``softact pipeline``: retarget → dataset → diffusion policy → evaluation, per method × seed, resumable.

A run folder (``--out``) holds ``config.json`` (the resolved :class:`PipelineConfig`),
``pipeline.log`` and one folder per stage, each with ``stage.json`` (its specification) and,
once complete, the atomic marker ``DONE.json`` (:mod:`softact.study.stages`)::

    retarget/<method>/seed<k>/<demo>.retarget.npz   every demo retargeted (softact-retarget/1)
    replay/<method>/seed<k>/metrics.json            open-loop replay on the seed's randomised hand
    dataset/<method>/seed<p>/episodes/*.npz         re-retargeted perturbed copies (the sources are in retarget/)
    train/<method>/seed<p>/                         the diffusion policy (softact.policy.train)
    eval/<method>/seed<p>/metrics.json              receding-horizon rollouts on the randomised hands
    fem/seed<k>/metrics.json                        with replay = fem: the seed's trajectories replayed in softact.sim
    report/results.md, report/figures/*.png, report/metrics.json

Seeds: ``k = 0 … seeds−1`` seed the retargeter (workspace sampling), the learned baseline and the
replay hand (joint stiffness ±10 %, capsule length ±5 %, base radius ±5 %, as in
:mod:`softact.study.compare`). The first ``policy_seeds`` of them also get a dataset (their
retargeted demos plus ``augment.copies`` perturbed re-retargeted copies per demo, made with the
same method), a policy (training seed ``diffusion.train.seed + p``) and an evaluation on the
replay hands of seeds ``0 … eval_hands−1``, so a policy's rollout on hand ``e`` meets the same
model mismatch as the replay of seed ``e``.

A stage is identified by its configuration, its inputs (the demos' bytes, the upstream stages'
hashes) and its code: the digest of the modules it runs (:data:`STAGE_CODE`, with every softact
module they import, and this module, whose stage bodies run them; comments and docstrings left
out, :func:`softact.study.stages.code_digest`). A code change redoes the stages that run it and
those downstream of them; the other stages are skipped.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import sys
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from softact.config import config_to_dict, require
from softact.demo import Demo, load_demo
from softact.errors import InputError
from softact.fileio import write_json_atomic
from softact.hands.spine import QuasiStaticSpineHand
from softact.policy.config import AugmentConfig, DiffusionTrainConfig
from softact.retarget.pipeline import tracking_hand
from softact.study.compare import CompareConfig, perturbed_hand, replay_metrics
from softact.study.contact import (
    ContactConfig,
    TaskScene,
    fingertip_contacts,
    task_scene,
)
from softact.study.fem import FemReplayConfig
from softact.study.forces import demo_finger_forces, force_error
from softact.study.hold import evaluate_grasp
from softact.study.learned import KeypointRegressor
from softact.study.methods import run_method
from softact.study.stages import StageRunner, code_digest, file_digest

log = logging.getLogger(__name__)

STAGES = ("retarget", "replay", "dataset", "train", "eval", "fem", "report")

STAGE_CODE: dict[str, tuple[str, ...]] = {
    "retarget": ("softact.study.methods",),
    "replay": ("softact.study.compare", "softact.study.contact", "softact.study.hold", "softact.study.forces"),
    "dataset": ("softact.study.methods", "softact.policy.augment"),
    "train": ("softact.policy.train", "softact.policy.policy", "softact.policy.data", "softact.study.contact"),
    "eval": ("softact.policy.evaluate", "softact.policy.policy", "softact.policy.data", "softact.policy.train",
             "softact.study.contact", "softact.study.hold", "softact.study.forces"),
    "fem": ("softact.study.fem", "softact.study.compare"),
}
"""The modules each stage kind runs: with every softact module they import, and this module's own
code (its stage bodies call them), they make the ``code`` digest of the stage's specification."""


def stage_code(kind: str) -> str:
    """The ``code`` digest of stage kind ``kind`` (:data:`STAGE_CODE` and their imports, plus this module)."""
    return code_digest(STAGE_CODE[kind], shallow=(__name__,))
"""Stage kinds in run order (``fem`` runs only with ``replay = fem``)."""


@dataclass(kw_only=True, frozen=True)
class PipelineConfig(CompareConfig):
    """The whole study: :class:`CompareConfig` (methods, seeds, replay-hand randomisation, learned
    baseline, base retarget config) plus the contact model, dataset, policy and evaluation."""

    policy_seeds: int = 1
    """Seeds (the first of ``seeds``) that get a dataset, a trained policy and its evaluation."""
    torque_limit: float | None = None
    """Bending-torque limit of the study's spine hand, N·m per joint and bending axis, replacing
    ``retarget.hand.torque_limit`` for every method, replay hand, dataset and policy (None = keep it).
    The presets set ``k Θ / J + F_max L`` from the demos (:mod:`softact.study.strength`, derivation in
    docs/results.md): the global default 0.05 N·m has no physical basis."""
    contact: ContactConfig = field(default_factory=ContactConfig)
    """Quasi-static contact model and task-success test."""
    augment: AugmentConfig = field(default_factory=lambda: AugmentConfig(copies=2))
    """Perturbed re-retargeted copies per demo in each dataset (see docs/policy.md)."""
    diffusion: DiffusionTrainConfig = field(default_factory=DiffusionTrainConfig)
    """Diffusion policy and its training (``augment`` inside it is unused: the pipeline augments)."""
    policy_steps: int | None = None
    """Optimiser steps of every policy, whatever its dataset's size (None = ``diffusion.train.epochs``
    passes). Sets ``diffusion.train.max_steps`` and ``schedule_steps`` (the cosine schedule ends at the
    last step) and raises ``epochs`` to at least this (an epoch has at least one step)."""
    observe_contacts: bool = True
    """Train on the fingertips the rollouts observe: each training episode's ``fingertip_actual`` (the
    retargeter's free-space pad centres) is replaced by the contact-resolved pad centres of its actuation
    on the hand it was retargeted for, against its task's object (as :class:`PlantOfHands` reports them
    in the evaluation). False = train on the free-space ones."""
    eval_hands: int = 5
    """Randomised replay hands (seeds 0 … eval_hands−1) each policy is rolled out on, once per demo."""
    eval_sampler: Literal["ddpm", "ddim"] = "ddim"
    """Sampler of the evaluation rollouts."""
    eval_steps: int | None = 10
    """Denoising steps of the evaluation sampler (None = the policy's own)."""
    eval_init_noise: float = 0.002
    """Half-range of the uniform noise on a rollout's initial actuation, N·m."""
    replay: Literal["quasi-static", "fem"] = "quasi-static"
    """``fem`` adds the replay of every retargeted trajectory in the Newton FEM simulator."""
    fem: FemReplayConfig = field(default_factory=FemReplayConfig)
    """FEM replay settings."""
    torch_threads: int | None = None
    """torch CPU threads for training and rollouts (None = torch's choice). On a shared CPU use 1:
    at load average 10 on the 2-core machine a training step took 3.6 s with 2 threads, 0.28 s with 1."""

    def __post_init__(self) -> None:
        require(self.torque_limit is None or self.torque_limit > 0, "torque_limit",
                f"must be > 0 N·m (or null), got {self.torque_limit}")
        if self.torque_limit is not None and self.retarget.hand.torque_limit != self.torque_limit:
            hand = dataclasses.replace(self.retarget.hand, torque_limit=float(self.torque_limit))
            object.__setattr__(self, "retarget", dataclasses.replace(self.retarget, hand=hand))
        if self.policy_steps is not None:
            tc = self.diffusion.train
            require(self.policy_steps >= 1, "policy_steps", f"must be >= 1, got {self.policy_steps}")
            require(tc.max_steps in (None, self.policy_steps), "diffusion.train.max_steps",
                    f"must be null or equal policy_steps = {self.policy_steps}, got {tc.max_steps}")
            require(tc.schedule_steps in (None, self.policy_steps), "diffusion.train.schedule_steps",
                    f"must be null or equal policy_steps = {self.policy_steps}, got {tc.schedule_steps}")
            require(tc.warmup_steps < self.policy_steps, "diffusion.train.warmup_steps",
                    f"must be < policy_steps = {self.policy_steps}, got {tc.warmup_steps}")
            train = dataclasses.replace(tc, max_steps=self.policy_steps, schedule_steps=self.policy_steps,
                                        epochs=max(tc.epochs, self.policy_steps))
            object.__setattr__(self, "diffusion", dataclasses.replace(self.diffusion, train=train))
        super().__post_init__()
        require(abs(self.contact.tip_radius - self.retarget.stage2.pad_radius) < 1e-12, "contact.tip_radius",
                f"must equal retarget.stage2.pad_radius = {self.retarget.stage2.pad_radius} m (Stage 2 tracks the pad "
                f"centre the contact model uses), got {self.contact.tip_radius}")
        require(1 <= self.policy_seeds <= self.seeds, "policy_seeds", f"must be in [1, seeds={self.seeds}], got {self.policy_seeds}")
        require(self.eval_hands >= 1, "eval_hands", f"must be >= 1, got {self.eval_hands}")
        require(self.eval_steps is None or self.eval_steps >= 1, "eval_steps", f"must be >= 1, got {self.eval_steps}")
        require(self.eval_init_noise >= 0, "eval_init_noise", f"must be >= 0 N·m, got {self.eval_init_noise}")
        require(self.torch_threads is None or self.torch_threads >= 1, "torch_threads", f"must be >= 1, got {self.torch_threads}")


@dataclass(eq=False)
class DemoInput:
    """One input demonstration."""

    path: Path
    stem: str
    demo: Demo
    digest: str
    scene: TaskScene


class PlantOfHands:
    """A :class:`softact.policy.evaluate.HandPlant` whose batch row ``i`` is ``hands[i]`` (quasi-static).

    The reported "fingertips" are the points Stage 2 tracks (the pad centres,
    :func:`softact.retarget.pipeline.tracking_hand`). With ``scenes`` (one :class:`TaskScene`, EE pose
    ``(T, 7)`` and contact config per row) they are contact-resolved: where each pad rests against
    the task's object at the current frame (``FingertipContacts.resolved_centre``, the contact
    search starting where the pad rested one frame before); the frame is 0 after :meth:`reset`
    and advances by one with every :meth:`step` after the first.
    """

    def __init__(self, hands: Sequence[QuasiStaticSpineHand], *, pad_radius: float = 0.0,
                 scenes: Sequence[tuple[TaskScene, np.ndarray]] | None = None, contact: ContactConfig | None = None) -> None:
        self.hands = list(hands)
        self.hand = self.hands[0]
        self.lower, self.upper = self.hand.actuation_limits()
        self._tracked = [tracking_hand(h, pad_radius) for h in self.hands]
        self._scenes = list(scenes) if scenes is not None else None
        if self._scenes is not None and len(self._scenes) != len(self.hands):
            raise InputError(f"plant: {len(self._scenes)} scenes for {len(self.hands)} hands")
        # Finger bodies do not move the contact-resolved fingertips the plant reports: leave them to the evaluation.
        self._contact = dataclasses.replace(contact or ContactConfig(tip_radius=pad_radius), finger_bodies=False)
        self._frame = 0
        self._steps = 0
        self._previous: list[np.ndarray | None] = [None] * len(self.hands)
        self._anchors: list[np.ndarray | None] = [None] * len(self.hands)

    def reset(self, actuation: np.ndarray) -> np.ndarray:
        """Start every row at ``actuation (B, N_f, A)``; fingertips ``(B, N_f, 3)``."""
        self._frame, self._steps = 0, 0
        return self._tips(actuation)

    def step(self, actuation: np.ndarray) -> np.ndarray:
        """Clip and apply one command per row; fingertips ``(B, N_f, 3)``."""
        if self._steps > 0:
            self._frame += 1
        self._steps += 1
        return self._tips(actuation)

    def _tips(self, actuation: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(actuation, dtype=float), self.lower, self.upper)
        if a.shape[0] != len(self.hands):
            raise InputError(f"plant: {a.shape[0]} rows but {len(self.hands)} hands")
        if self._scenes is None:
            return np.stack([h.fingertip_positions(a[i]) for i, h in enumerate(self._tracked)])
        if self._frame == 0 and self._steps <= 1:
            self._previous = [None] * len(self.hands)
            self._anchors = [None] * len(self.hands)
        out = []
        for i, (h, (scene, ee)) in enumerate(zip(self.hands, self._scenes)):
            t = min(self._frame, scene.num_frames - 1)
            c = fingertip_contacts(h, a[i][None], ee[t : t + 1], scene.frame(t), self._contact, previous=self._previous[i],
                                   previous_anchor=self._anchors[i])
            self._previous[i], self._anchors[i] = c.resolved_local, c.anchor_local
            out.append(c.resolved_centre[0])
        return np.stack(out)


@contextlib.contextmanager
def run_logging(path: Path) -> Iterator[None]:
    """Send ``softact`` INFO records to ``path`` (and warnings to stderr) for the duration of a run."""
    logger = logging.getLogger("softact")
    old_level, old_propagate = logger.level, logger.propagate
    fmt = logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s")
    path.parent.mkdir(parents=True, exist_ok=True)
    file_handler = logging.FileHandler(path, encoding="utf-8")
    file_handler.setFormatter(fmt)
    console = logging.StreamHandler(sys.stderr)
    console.setLevel(max(logging.getLogger().getEffectiveLevel(), logging.INFO))
    console.setFormatter(logging.Formatter("%(levelname)s %(name)s: %(message)s"))
    logger.addHandler(file_handler)
    logger.addHandler(console)
    logger.setLevel(logging.INFO)
    logger.propagate = False
    try:
        yield
    finally:
        logger.removeHandler(file_handler)
        logger.removeHandler(console)
        file_handler.close()
        logger.setLevel(old_level)
        logger.propagate = old_propagate


class Pipeline:
    """The study over ``demos`` with ``cfg``, writing into ``out``.

    Args:
        demos: ``softact-demo/1`` files made by ``softact make-demo`` (their task has an object model).
        cfg: The study configuration.
        out: Run folder.
        command: The command line, recorded in the report.
        docs: Where to write ``results.md`` and ``figures/results_*.png`` besides ``out/report`` (None: nowhere).

    Raises:
        InputError: Unreadable demos, duplicate demo names, or demos without an object model.
    """

    def __init__(self, demos: Sequence[str | Path], cfg: PipelineConfig, out: str | Path, *, command: str = "",
                 docs: str | Path | None = None) -> None:
        if not demos:
            raise InputError("pipeline: no demos given")
        self.cfg = cfg
        self.out = Path(out)
        self.command = command
        self.docs = Path(docs) if docs is not None else None
        self.inputs: list[DemoInput] = []
        for p in demos:
            path = Path(p)
            demo = load_demo(path)
            stem = path.name.removesuffix(".npz")
            if any(d.stem == stem for d in self.inputs):
                raise InputError(f"{path}: another demo is also called {stem!r}; demo file names must be unique")
            self.inputs.append(DemoInput(path, stem, demo, file_digest(path), task_scene(demo, include_inertia=cfg.contact.include_inertia)))
        self.runner = StageRunner()
        self._regressors: dict[int, KeypointRegressor] = {}
        self._hashes: dict[str, str] = {}

    # -- helpers ---------------------------------------------------------------------------
    def retarget_config(self, seed: int) -> Any:
        """The base retarget config of seed ``seed``."""
        return dataclasses.replace(self.cfg.retarget, seed=seed)

    def replay_hand(self, seed: int) -> QuasiStaticSpineHand:
        """The randomised hand of seed ``seed`` (the same as :func:`softact.study.compare.compare_methods`)."""
        return QuasiStaticSpineHand(perturbed_hand(self.cfg.retarget.hand, self.cfg, np.random.default_rng([seed, 1])))

    def regressor(self, seed: int) -> KeypointRegressor:
        """The learned baseline of seed ``seed``, fitted on the nominal hand (cached; deterministic)."""
        if seed not in self._regressors:
            self._regressors[seed] = KeypointRegressor(samples=self.cfg.regressor_samples, neighbours=self.cfg.regressor_neighbours,
                                                       random_state=seed).fit(tracking_hand(QuasiStaticSpineHand(self.cfg.retarget.hand), self.cfg.retarget.stage2.pad_radius))
        return self._regressors[seed]

    def _dir(self, kind: str, method: str, seed: int) -> Path:
        return self.out / kind / method / f"seed{seed}"

    def fem_worlds(self) -> list[tuple[str, DemoInput]]:
        """``(method, demo)`` of each world of a seed's FEM stage, in world order (methods sorted, demos as given)."""
        return [(m, d) for m in sorted(self.cfg.methods) for d in self.inputs]

    def fem_seeds(self) -> int:
        """How many retargeting seeds the FEM replay covers (the first ``fem.seeds``, at most ``seeds``)."""
        return self.cfg.seeds if self.cfg.fem.seeds is None else min(self.cfg.fem.seeds, self.cfg.seeds)

    def fem_dir(self, seed: int) -> Path:
        """Folder of the FEM replay stage of retargeting seed ``seed``."""
        return self.out / "fem" / f"seed{seed}"

    def retarget_file(self, method: str, seed: int, stem: str) -> Path:
        """The retargeted trajectory of demo ``stem`` by ``method`` with retargeting seed ``seed``."""
        return self._dir("retarget", method, seed) / f"{stem}.retarget.npz"

    def _files(self, method: str, seed: int) -> list[Path]:
        return [self.retarget_file(method, seed, d.stem) for d in self.inputs]

    def _grasp(self, hand: QuasiStaticSpineHand, actuation: np.ndarray, ee_pose: np.ndarray, d: DemoInput,
               mapping: np.ndarray) -> tuple[dict[str, Any], np.ndarray]:
        """Success, contact and force metrics of one trajectory, and its contact-resolved pad centres (EE frame)."""
        contacts = fingertip_contacts(hand, actuation, ee_pose, d.scene, self.cfg.contact)
        grasp = evaluate_grasp(contacts, d.scene, self.cfg.contact)
        grasp.pop("margins")
        forces = force_error(contacts.force_on_finger, demo_finger_forces(d.demo, mapping), d.scene.end_frame)
        return {**grasp, **{f"force_{k}": v for k, v in forces.items()}}, contacts.resolved_centre

    # -- stages ----------------------------------------------------------------------------
    def stage_retarget(self, method: str, seed: int) -> str:
        """Retarget every demo with ``method`` and seed ``seed``; returns the stage hash."""
        rcfg = self.retarget_config(seed)
        spec = {"stage": "retarget", "method": method, "seed": seed, "retarget": config_to_dict(rcfg),
                "demos": {d.stem: d.digest for d in self.inputs}, "code": stage_code("retarget")}
        if method == "learned":
            spec["regressor"] = {"samples": self.cfg.regressor_samples, "neighbours": self.cfg.regressor_neighbours}

        def body(folder: Path, resume: bool) -> dict[str, Any]:
            hand = QuasiStaticSpineHand(rcfg.hand)
            reg = self.regressor(seed) if method == "learned" else None
            rmse = {}
            for d in self.inputs:
                res = run_method(method, d.demo, hand, rcfg, regressor=reg, demo_path=str(d.path))
                res.save(folder / f"{d.stem}.retarget.npz")
                rmse[d.stem] = float(np.sqrt(np.mean(res.tracking_rmse**2)))
            if reg is not None:  # how well the baseline inverts its own simulated data (the report quotes it)
                write_json_atomic(folder / "regressor.json", {
                    "train_error": reg.train_error_, "tip_spread": reg.tip_spread_, "samples": reg.samples,
                    "neighbours": reg.neighbours, "smoothness": reg.smoothness, "max_curl": reg.max_curl,
                    "sample_range": [reg.sample_lower_.tolist(), reg.sample_upper_.tolist()]})
            return {"nominal_rmse": rmse}

        _, h = self.runner.run(f"retarget/{method}/seed{seed}", self._dir("retarget", method, seed), spec, body)
        return h

    def stage_replay(self, method: str, seed: int, upstream: str) -> str:
        """Open-loop replay of every retargeted demo on the randomised hand of ``seed``: tracking, success, forces."""
        spec = {"stage": "replay", "retarget": upstream, "seed": seed, "contact": config_to_dict(self.cfg.contact),
                "perturbation": [self.cfg.stiffness_scale, self.cfg.length_scale, self.cfg.radius_scale],
                "code": stage_code("replay")}

        def body(folder: Path, resume: bool) -> dict[str, Any]:
            from softact.retarget import load_result

            hand = self.replay_hand(seed)
            rows = []
            for d, f in zip(self.inputs, self._files(method, seed)):
                res = load_result(f)
                # Tracking is measured where the pads actually are: blocked by the object (contact-resolved).
                grasp, replayed = self._grasp(hand, res.actuation, res.ee_pose, d, res.finger_mapping)
                free = tracking_hand(hand, self.cfg.retarget.stage2.pad_radius).fingertip_positions(res.actuation)
                row = {"demo": d.stem, "task": d.demo.task, "method": method, "seed": seed,
                       "nominal_rmse": float(np.sqrt(np.mean(res.tracking_rmse**2))), "alignment_scale": res.alignment_scale,
                       "mapping": res.finger_mapping.tolist(),
                       **replay_metrics(replayed, res.fingertip_target, res.fingertip_reference),
                       "free_space_rmse": float(np.sqrt(np.mean(np.sum((free - res.fingertip_target) ** 2, axis=-1)))),
                       **grasp}
                rows.append(row)
            write_json_atomic(folder / "metrics.json", {"rows": rows, "hand": config_to_dict(hand.config)})
            return {"success": [r["success"] for r in rows]}

        _, h = self.runner.run(f"replay/{method}/seed{seed}", self._dir("replay", method, seed), spec, body)
        return h

    def stage_dataset(self, method: str, seed: int, upstream: str) -> str:
        """Perturbed re-retargeted copies of every demo with ``method`` (the dataset = sources + copies)."""
        spec = {"stage": "dataset", "retarget": upstream, "augment": config_to_dict(self.cfg.augment),
                "code": stage_code("dataset")}

        def body(folder: Path, resume: bool) -> dict[str, Any]:
            rcfg = self.retarget_config(seed)
            reg = self.regressor(seed) if method == "learned" else None
            files = []
            (folder / "episodes").mkdir(exist_ok=True)
            for i, d in enumerate(self.inputs):
                for k in range(self.cfg.augment.copies):
                    hand_cfg, demo = self.perturbed(seed, i, k)
                    res = run_method(method, demo, QuasiStaticSpineHand(hand_cfg),
                                     dataclasses.replace(rcfg, hand=hand_cfg), regressor=reg, demo_path=str(d.path))
                    path = folder / "episodes" / f"{d.stem}.aug{k}.retarget.npz"
                    res.save(path)
                    files.append(path.name)
            return {"augmented": files}

        _, h = self.runner.run(f"dataset/{method}/seed{seed}", self._dir("dataset", method, seed), spec, body)
        return h

    def perturbed(self, seed: int, index: int, copy: int) -> tuple[Any, Demo]:
        """Hand config and demo of perturbed copy ``copy`` of input ``index`` in the dataset of seed ``seed``."""
        from softact.policy.augment import perturb_demo, perturb_hand

        rng = np.random.default_rng([self.cfg.augment.seed, seed, index, copy])
        hand_cfg = perturb_hand(self.retarget_config(seed).hand, rng, self.cfg.augment)
        return hand_cfg, perturb_demo(self.inputs[index].demo, rng, self.cfg.augment)

    def perturbed_scene(self, demo: Demo, source: Demo) -> TaskScene:
        """The :class:`TaskScene` of a perturbed copy ``demo`` of ``source``: the per-frame extras (phase labels,
        support flags) resampled to its frames, nearest source frame (:func:`softact.policy.augment.perturb_demo`
        resamples the poses, not the extras)."""
        extras = dict(source.extras)
        if demo.num_frames != source.num_frames:
            idx = np.round(np.arange(demo.num_frames) * (source.num_frames - 1) / max(demo.num_frames - 1, 1)).astype(np.int64)
            for key, value in source.extras.items():
                arr = np.asarray(value)
                if arr.ndim >= 1 and arr.shape[0] == source.num_frames:
                    extras[key] = arr[idx]
        return task_scene(dataclasses.replace(demo, extras=extras), include_inertia=self.cfg.contact.include_inertia)

    def resolved_fingertips(self, hand_cfg: Any, actuation: np.ndarray, ee_pose: np.ndarray, scene: TaskScene) -> np.ndarray:
        """Contact-resolved pad centres ``(T, N_f, 3)`` (EE frame, m) of ``actuation`` on ``hand_cfg`` against ``scene``,
        as :class:`PlantOfHands` reports them (finger bodies off)."""
        contact = dataclasses.replace(self.cfg.contact, finger_bodies=False)
        return fingertip_contacts(QuasiStaticSpineHand(hand_cfg), actuation, ee_pose, scene, contact).resolved_centre

    def episodes(self, method: str, seed: int) -> tuple[list[Any], list[str]]:
        """Training episodes of (method, seed): sources named ``<demo>``, copies ``<demo>#augK``.

        With ``observe_contacts`` their ``fingertip_actual`` are the contact-resolved pad centres
        (:meth:`resolved_fingertips`; copies against the scene of their perturbed demo, on their perturbed hand).
        """
        from softact.policy.data import load_episode

        eps, files = [], []
        for d, f in zip(self.inputs, self._files(method, seed)):
            ep = load_episode(f)
            ep.name = d.stem
            if self.cfg.observe_contacts:
                ep.fingertip_actual = self.resolved_fingertips(self.retarget_config(seed).hand, ep.actuation, ep.ee_pose, d.scene)
            eps.append(ep)
            files.append(str(f))
        for i, d in enumerate(self.inputs):
            for k in range(self.cfg.augment.copies):
                f = self._dir("dataset", method, seed) / "episodes" / f"{d.stem}.aug{k}.retarget.npz"
                ep = load_episode(f)
                ep.name = f"{d.stem}#aug{k}"
                if self.cfg.observe_contacts:
                    hand_cfg, demo = self.perturbed(seed, i, k)
                    scene = self.perturbed_scene(demo, d.demo)
                    ep.fingertip_actual = self.resolved_fingertips(hand_cfg, ep.actuation, ep.ee_pose, scene)
                eps.append(ep)
                files.append(str(f))
        return eps, files

    def train_config(self, seed: int) -> DiffusionTrainConfig:
        """The diffusion config of policy seed ``seed`` (training seed offset by it, no augmentation inside,
        no validation split: ``val_fraction`` 0, since :meth:`stage_eval` rolls the policy out on every demo,
        so a held-out demo would be evaluated as if it had been trained on)."""
        dc = self.cfg.diffusion
        return dataclasses.replace(dc, train=dataclasses.replace(dc.train, seed=dc.train.seed + seed, val_fraction=0.0),
                                   augment=dataclasses.replace(dc.augment, copies=0))

    def stage_train(self, method: str, seed: int, upstream: str) -> str:
        """Train the diffusion policy of (method, seed) (resumes a partial run from its checkpoint)."""
        tcfg = self.train_config(seed)
        spec = {"stage": "train", "dataset": upstream, "diffusion": config_to_dict(tcfg), "code": stage_code("train")}
        if self.cfg.observe_contacts:
            spec["observe_contacts"] = config_to_dict(self.cfg.contact)

        def body(folder: Path, resume: bool) -> dict[str, Any]:
            from softact.policy.policy import recover_staged
            from softact.policy.train import train

            eps, files = self.episodes(method, seed)
            if resume:
                recover_staged(folder / "checkpoint")  # a crash mid checkpoint swap leaves the previous one aside
            resume = resume and (folder / "checkpoint").is_dir()
            # The stage owns its folder: without a checkpoint to continue, whatever a crashed run left is replaced.
            result = train(tcfg, eps, folder, resume=resume, overwrite=not resume, data_files=files, progress=True)
            return {"epochs": result.epochs, "steps": result.steps,
                    "final_loss": result.train_loss[-1] if result.train_loss else None}

        _, h = self.runner.run(f"train/{method}/seed{seed}", self._dir("train", method, seed), spec, body)
        return h

    def stage_eval(self, method: str, seed: int, upstream: str) -> str:
        """Roll the policy out (receding horizon) on the randomised hands; tracking, success, forces per rollout."""
        spec = {"stage": "eval", "train": upstream, "hands": self.cfg.eval_hands, "sampler": self.cfg.eval_sampler,
                "steps": self.cfg.eval_steps, "init_noise": self.cfg.eval_init_noise, "contact": config_to_dict(self.cfg.contact),
                "perturbation": [self.cfg.stiffness_scale, self.cfg.length_scale, self.cfg.radius_scale],
                "code": stage_code("eval")}

        def body(folder: Path, resume: bool) -> dict[str, Any]:
            from softact.policy.data import load_episode
            from softact.policy.evaluate import EvalConfig, PolicyController, evaluate
            from softact.policy.policy import DiffusionPolicy
            from softact.policy.train import resolve_device

            policy = DiffusionPolicy.from_pretrained(self._dir("train", method, seed), device=resolve_device(self.cfg.diffusion.train.device))
            policy.set_sampler(self.cfg.eval_sampler, self.cfg.eval_steps)
            eps = [load_episode(f) for f in self._files(method, seed)]
            n = len(eps)
            hands = [self.replay_hand(e) for e in range(self.cfg.eval_hands) for _ in range(n)]
            ecfg = EvalConfig(episodes=n * self.cfg.eval_hands, seed=10_000 * (seed + 1), init_noise=self.cfg.eval_init_noise)
            scenes = [(self.inputs[i % n].scene, eps[i % n].ee_pose) for i in range(len(hands))]
            plant = PlantOfHands(hands, pad_radius=self.cfg.retarget.stage2.pad_radius, scenes=scenes, contact=self.cfg.contact)
            rollouts, metrics = evaluate(PolicyController(policy), plant, eps, policy.obs_layout, ecfg, batch_size=len(hands))
            rows = []
            for i, (r, m) in enumerate(zip(rollouts, metrics["per_episode"])):
                d = self.inputs[i % n]
                rows.append({"demo": d.stem, "task": d.demo.task, "method": method, "policy_seed": seed, "hand_seed": i // n,
                             "rmse_target": m["rmse_target"], "rmse_reference": m["rmse_reference"],
                             **self._grasp(hands[i], r.actuation, r.episode.ee_pose, d, r.episode.finger_mapping)[0]})
            write_json_atomic(folder / "metrics.json", {"rows": rows, "sampler": [self.cfg.eval_sampler, self.cfg.eval_steps]})
            return {"success_rate": float(np.mean([r["success"] for r in rows]))}

        _, h = self.runner.run(f"eval/{method}/seed{seed}", self._dir("eval", method, seed), spec, body)
        return h

    def stage_fem(self, upstream: dict[tuple[str, int], str]) -> list[str]:
        """Replay the retargeted trajectories in the FEM simulator: one stage per retargeting seed (``fem/seedS``),
        whose worlds are that seed's trajectories of every method and demo; returns the stages' hashes.

        With ``fem.seeds`` set, only the first ``fem.seeds`` seeds. ``fem.seeds`` and ``fem.workers`` change
        which stages run and how, not their results, so they are left out of the stages' specifications (raising
        ``fem.seeds`` later replays only the new seeds).
        """
        n = self.fem_seeds()
        fem = {k: v for k, v in config_to_dict(self.cfg.fem).items() if k not in ("seeds", "workers")}
        hashes = []
        for seed in range(n):
            mine = {m: h for (m, s), h in sorted(upstream.items()) if s == seed}
            spec = {"stage": "fem", "seed": seed, "retarget": mine, "fem": fem, "code": stage_code("fem")}

            def body(folder: Path, resume: bool, seed: int = seed, methods: tuple[str, ...] = tuple(mine)) -> dict[str, Any]:
                from softact.retarget import load_result
                from softact.study.fem import replay_fem

                keys = self.fem_worlds()
                if sorted({m for m, _ in keys}) != sorted(methods):
                    raise InputError(f"FEM replay seed {seed}: retargeted methods {sorted(methods)} are not the run's {sorted(self.cfg.methods)}")
                results = [load_result(self.retarget_file(m, seed, d.stem)) for m, d in keys]
                fps = {r.fps for r in results}
                if len(fps) != 1:
                    raise InputError(f"FEM replay: the demos have different frame rates {sorted(fps)}; replay them separately")
                tips, info = replay_fem([r.actuation for r in results], [r.ee_pose for r in results], fps.pop(), results[0].hand,
                                        self.cfg.fem)
                rows, diverged = [], []
                for k, ((m, d), r, tip) in enumerate(zip(keys, results, tips)):
                    if k in info.get("diverged", ()):  # reported, not averaged: its fingertips are NaN from the divergence on
                        diverged.append({"demo": d.stem, "task": d.demo.task, "method": m, "seed": seed})
                        continue
                    t = tip.shape[0]
                    rows.append({"demo": d.stem, "task": d.demo.task, "method": m, "seed": seed, "frames": t,
                                 **replay_metrics(tip, r.fingertip_target[:t], r.fingertip_reference[:t]),
                                 "quasi_static_rmse": float(np.sqrt(np.mean(np.sum((r.fingertip_actual[:t] - tip) ** 2, axis=-1))))})
                write_json_atomic(folder / "metrics.json", {"rows": rows, "diverged": diverged, "info": info})
                return {"device": info["device"], "worlds": info["worlds"], "replay_s": info["replay_s"], "diverged": len(diverged)}

            _, h = self.runner.run(f"fem/seed{seed}", self.fem_dir(seed), spec, body)
            hashes.append(h)
        return hashes

    # -- the run ---------------------------------------------------------------------------
    def run(self, stages: Sequence[str] = STAGES) -> dict[str, Any]:
        """Run the requested stage kinds (in pipeline order; each reads its inputs from earlier stages' folders).

        Returns:
            ``{"records": [...], "report": path or None, "seconds": wall time}``.

        Raises:
            InputError: An unknown stage kind, or a stage whose inputs are missing.
        """
        from tqdm import tqdm

        unknown = sorted(set(stages) - set(STAGES))
        if unknown:
            raise InputError(f"--stages: unknown {unknown}; choose from {list(STAGES)}")
        want = set(stages)
        cfg = self.cfg
        if cfg.torch_threads is not None:
            import torch

            torch.set_num_threads(cfg.torch_threads)
        t0 = time.perf_counter()
        self.out.mkdir(parents=True, exist_ok=True)
        with run_logging(self.out / "pipeline.log"):
            write_json_atomic(self.out / "config.json", {"config": config_to_dict(cfg), "demos": [str(d.path) for d in self.inputs],
                                                          "command": self.command})
            log.info("pipeline %s: %d demos, methods %s, %d seeds (%d with a policy)", self.out, len(self.inputs),
                     list(cfg.methods), cfg.seeds, cfg.policy_seeds)
            jobs = [(m, s) for m in cfg.methods for s in range(cfg.seeds)]
            n_jobs = len(jobs) * (("retarget" in want) + ("replay" in want)) + \
                cfg.policy_seeds * len(cfg.methods) * sum(k in want for k in ("dataset", "train", "eval"))
            n_fem = self.fem_seeds() if "fem" in want and cfg.replay == "fem" else 0
            bar = tqdm(total=n_jobs + n_fem, desc="pipeline", unit="stage")
            retarget_hash: dict[tuple[str, int], str] = {}
            for m, s in jobs:
                bar.set_postfix_str(f"retarget {m} seed {s}")
                retarget_hash[(m, s)] = self._need("retarget", m, s, self.stage_retarget, "retarget" in want)
                bar.update("retarget" in want)
                if "replay" in want:
                    bar.set_postfix_str(f"replay {m} seed {s}")
                    self.stage_replay(m, s, retarget_hash[(m, s)])
                    bar.update(1)
            for m in cfg.methods:
                for s in range(cfg.policy_seeds):
                    h = retarget_hash[(m, s)]
                    for kind, fn in (("dataset", self.stage_dataset), ("train", self.stage_train), ("eval", self.stage_eval)):
                        if kind in want:
                            bar.set_postfix_str(f"{kind} {m} seed {s}")
                            h = fn(m, s, h)
                            bar.update(1)
                        else:
                            h = self._done_hash(kind, m, s)
            if "fem" in want and cfg.replay == "fem":
                bar.set_postfix_str("fem replay")
                self.stage_fem(retarget_hash)
                bar.update(n_fem)
            bar.close()
            seconds = time.perf_counter() - t0
            report_path = None
            if "report" in want:
                from softact.study.report import write_report

                report_path = write_report(self, seconds)
            log.info("pipeline finished in %.1f s", seconds)
        return {"records": self.runner.records, "report": report_path, "seconds": seconds}

    def _done_hash(self, kind: str, method: str, seed: int) -> str:
        """Hash of a completed stage run earlier (for stages not run now), or '' when absent."""
        marker = self._dir(kind, method, seed) / "DONE.json"
        return str(json.loads(marker.read_text(encoding="utf-8")).get("hash", "")) if marker.is_file() else ""

    def _need(self, kind: str, method: str, seed: int, fn: Any, run: bool) -> str:
        if run:
            return str(fn(method, seed))
        h = self._done_hash(kind, method, seed)
        if not h:
            raise InputError(f"stage {kind}/{method}/seed{seed} has not completed in {self.out}; include '{kind}' in --stages")
        return h
