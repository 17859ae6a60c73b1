"""Iterative learning with a simulated teacher (Sauser et al. 2012, Algorithm 1 and §4.3).

Demonstration (teleoperation) → model Ω0; then per round: tactile correction while the current
model runs (only ``(θ, s)`` kept for replay; Ω̃ is learned from this phase's polluted
``(θ, s, φ)``), self-demonstration (replay of the corrected ``(θ, s)`` with no teacher, recording
``(θ, s, φ)``) and model learning. Reuse starts the correction on object B from object A's model.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from softact.config import require
from softact.errors import InputError
from softact.rigid.grasp.controller import ControllerGains
from softact.rigid.grasp.episode import (
    CorrectionTeacher, ModelPolicy, NoTeacher, PerturbTeacher, ReplayPolicy, TeleopPolicy, Trace, run_episode,
)
from softact.rigid.grasp.gmr import ReliableGMR
from softact.rigid.grasp.hand import ThreeDigitHand
from softact.rigid.grasp.metrics import GROUPS, contact_error, range_of_motion, shakiness, time_in_force_closure, within_model
from softact.rigid.grasp.newton_sim import NewtonSimConfig
from softact.rigid.grasp.objects import GraspObject
from softact.rigid.grasp.scene import nominal_pose, object_start
from softact.rigid.grasp.sim import PenaltyGraspSim, SimConfig

log = logging.getLogger(__name__)

MIN_FIT_SAMPLES = 20
"""Fewest valid samples (all fingertips touching, object held) a model is fitted on."""


class TooFewValidSamples(InputError):
    """A trace has fewer than :data:`MIN_FIT_SAMPLES` valid samples to fit a model on (the object was
    not held); the message gives the counts."""


@dataclass(kw_only=True, frozen=True)
class LearningConfig:
    """Teacher, model and evaluation settings of the learning loop."""

    sim: SimConfig = field(default_factory=SimConfig)
    """Simulator parameters."""
    simulator: Literal["numpy", "newton"] = "newton"
    """Backend: Newton (default; solver and substep in ``newton``) or the NumPy penalty simulator
    (a fast stand-in for unit tests)."""
    newton: NewtonSimConfig = field(default_factory=NewtonSimConfig)
    """Newton solver settings (used when ``simulator`` is ``newton``)."""
    gains: ControllerGains = field(default_factory=ControllerGains)
    """Controller gains (Eq. 9)."""
    sample_dt: float = 0.02
    """Recording period, s (20 ms in the paper)."""
    demo_duration: float = 6.0
    """Teleoperated demonstration length, s."""
    correction_duration: float = 20.0
    """Tactile correction length per round, s."""
    eval_duration: float = 15.0
    """Perturbation trial length, s."""
    squeeze: float = 0.010
    """Depth by which the teleoperated fingertip targets sit inside the object, m."""
    teleop_jitter_deg: float = 1.5
    """Amplitude of the teleoperator's tremor per joint, degrees."""
    correction_force: float = 0.5
    """Amplitude of the teacher's common fingertip force, N."""
    press_force: float = 0.25
    """Teacher's press of each fingertip toward the object, N."""
    touch_gain: float = 1.0
    """Force of the teacher's finger on the taxel pad per newton applied, N/N."""
    replay_sigma_deg: float = 4.0
    """Pose tolerance that sets λ during self-demonstration, degrees."""
    predict_dt: float = 0.02
    """Period of the model prediction (projection + GMR), s; targets are held in between."""
    pre_grasp_duration: float = 1.0
    """Position-controlled grasp acquisition before every recorded phase, s."""
    lambda_sigma_floor_deg: float = 5.0
    """Per-joint standard deviation added to Σ̂_θθ when computing λ (Eq. 8), degrees."""
    perturb_force: float = 0.5
    """Amplitude of the evaluation sweep force on the object, N."""
    perturb_torque: float = 0.012
    """Amplitude of the evaluation pitching torque, N·m."""
    fc_friction: float = 0.5
    """Friction coefficient assumed by the force-closure test (below the simulated 1.0)."""
    s_min: float = 1.5
    """Reliability threshold s_min (Eq. 3) and contact level, sensor units."""
    s_max: float = 6.0
    """Reliability threshold s_max (Eq. 3), sensor units."""
    beta: float = 2.0
    """Membership threshold in standard deviations (η = exp(-½β²))."""
    k_max: int = 6
    """Largest K tried by BIC."""
    corrupt_mean: float = 0.1
    """Mean of the corrupted fingertip's taxel noise, sensor units."""
    corrupt_std: float = 0.3
    """Standard deviation of the corrupted fingertip's taxel noise, sensor units."""

    def __post_init__(self) -> None:
        for name in ("sample_dt", "predict_dt", "demo_duration", "correction_duration", "eval_duration", "squeeze", "replay_sigma_deg", "beta"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        for name in ("teleop_jitter_deg", "correction_force", "press_force", "touch_gain", "perturb_force", "perturb_torque", "fc_friction",
                     "corrupt_mean", "corrupt_std", "pre_grasp_duration", "lambda_sigma_floor_deg"):
            v = getattr(self, name)
            require(np.isfinite(v) and v >= 0, name, f"must be finite and >= 0, got {v}")
        require(self.s_max > self.s_min >= 0, "s_max", f"need s_max > s_min >= 0, got s_min={self.s_min}, s_max={self.s_max}")
        require(self.k_max >= 1, "k_max", f"must be >= 1, got {self.k_max}")
        for name in ("sample_dt", "predict_dt"):
            r = getattr(self, name) / self.sim.control_dt
            require(abs(r - round(r)) < 1e-9 and r >= 1, name, f"must be a multiple of sim.control_dt={self.sim.control_dt} s")


class GraspLab:
    """Runs the phases of the learning loop for one object on one simulator.

    Args:
        obj: The object.
        config: Learning settings.
        seed: Seed of every random draw of this lab (teacher, noise, EM).
        eval_seed: With ``None`` (the default) evaluations draw their perturbation and sensor noise
            from the lab's one generator in turn, so every evaluation meets a different
            perturbation. Given, every :meth:`evaluate` call starts a fresh generator from this
            seed: common random numbers, the same perturbation signal (and noise stream) for
            every model evaluated, so paired comparisons of models differ by the model alone.
    """

    def __init__(self, obj: GraspObject, config: LearningConfig, seed: int, eval_seed: int | None = None) -> None:
        self.obj = obj
        self.cfg = config
        self.hand = ThreeDigitHand()
        if config.simulator == "newton":
            from softact.rigid.grasp.newton_sim import NewtonGraspSim

            self.sim = NewtonGraspSim(config.sim, self.hand, config.newton)
        else:
            self.sim = PenaltyGraspSim(config.sim, self.hand)
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        self.eval_seed = eval_seed
        self.theta_squeeze, self.theta_touch = nominal_pose(self.hand, obj, config.squeeze)
        self.x0 = object_start(obj)
        self._hold = int(round(config.predict_dt / config.sim.control_dt))
        self.fallbacks: list[dict] = []
        """Refinement fits that had too few valid samples and kept the previous model instead
        (``{"phase", "valid", "samples"}`` each), for the study's unit results."""

    def _run(self, policy, teacher, duration: float, theta0: np.ndarray | None = None, corrupt: tuple[int, float, float] | None = None, pre_grasp: bool = True,
             rng: np.random.Generator | None = None) -> Trace:
        c = self.cfg
        return run_episode(
            self.sim, self.hand, self.obj, self.theta_touch if theta0 is None else theta0, self.x0, policy, teacher,
            duration=duration, sample_dt=c.sample_dt, gains=c.gains, contact_level=c.s_min, fc_friction=c.fc_friction,
            rng=self.rng if rng is None else rng, corrupt=corrupt, pre_grasp=(self.theta_squeeze, c.pre_grasp_duration) if pre_grasp else None,
        )

    def _steps(self, duration: float) -> int:
        return int(round(duration / self.sim.control_dt))

    def fit(self, trace: Trace) -> ReliableGMR:
        """Fit a model on the valid samples of a trace (all fingertips touching, object held).

        Raises:
            TooFewValidSamples: Fewer than :data:`MIN_FIT_SAMPLES` valid samples (the counts are in the message).
        """
        keep = trace.in_contact.all(axis=1) & ~trace.dropped
        if keep.sum() < MIN_FIT_SAMPLES:
            raise TooFewValidSamples(f"GraspLab.fit ({self.obj.name}): only {int(keep.sum())} of {keep.size} samples have every fingertip "
                             f"in contact and the object held (dropped in {int(trace.dropped.sum())}); need >= {MIN_FIT_SAMPLES}")
        data = trace.data()[keep]
        c = self.cfg
        return ReliableGMR(k_range=(1, c.k_max), s_min=c.s_min, s_max=c.s_max, beta=c.beta, random_state=int(self.rng.integers(2**31))).fit(data)

    def demonstrate(self) -> Trace:
        """Teleoperated demonstration of the initial grasp (position control, tremor)."""
        c = self.cfg
        pol = TeleopPolicy(self.theta_squeeze, np.deg2rad(c.teleop_jitter_deg), self.sim.control_dt, self.rng)
        return self._run(pol, NoTeacher(), c.demo_duration)

    def correct(self, model: ReliableGMR) -> Trace:
        """Tactile correction while ``model`` runs; the returned trace's ``s``/``φ`` are polluted."""
        c = self.cfg
        teacher = CorrectionTeacher(self._steps(c.correction_duration), self.sim.control_dt, c.correction_force, c.press_force, c.touch_gain, self.rng)
        return self._run(ModelPolicy(model, sigma_floor=np.deg2rad(c.lambda_sigma_floor_deg), hold_steps=self._hold), teacher, c.correction_duration)

    def self_demonstrate(self, corrected: Trace) -> Trace:
        """Replay the corrected ``(θ, s)`` sequence without the teacher and record ``(θ, s, φ)``."""
        c = self.cfg
        every = int(round(c.sample_dt / self.sim.control_dt))
        pol = ReplayPolicy(corrected.theta, corrected.s, every, np.deg2rad(c.replay_sigma_deg))
        return self._run(pol, NoTeacher(), corrected.theta.shape[0] * c.sample_dt)

    def _fit_or_keep(self, trace: Trace, model: ReliableGMR, phase: str) -> ReliableGMR:
        """Fit on ``trace``; with too few valid samples warn, record it in :attr:`fallbacks` and keep ``model``."""
        try:
            return self.fit(trace)
        except TooFewValidSamples as exc:
            valid = int((trace.in_contact.all(axis=1) & ~trace.dropped).sum())
            log.warning("%s; keeping the previous model as the %s model", exc, phase)
            self.fallbacks.append({"phase": phase, "valid": valid, "samples": int(trace.theta.shape[0])})
            return model

    def refine(self, model: ReliableGMR) -> tuple[ReliableGMR, ReliableGMR]:
        """One correction–replay–learning round: returns ``(Ω̃ from correction data, Ω from replay)``.

        A phase with too few valid samples to fit (the object was lost) keeps ``model`` for that
        phase and is recorded in :attr:`fallbacks`; the teacher of the paper would redo it.
        """
        corrected = self.correct(model)
        tilde = self._fit_or_keep(corrected, model, "correction")
        replay = self.self_demonstrate(corrected)
        return tilde, self._fit_or_keep(replay, model, "replay")

    def develop(self, rounds: int = 2) -> dict[str, ReliableGMR]:
        """Demonstration–Refinement–Refinement: Ω0 → Ω̃1 → Ω1 → Ω̃2 → Ω2 (``rounds`` refinements).

        Returns:
            ``{"Omega0": …, "Omega1~": …, "Omega1": …, …}`` up to round ``rounds``.

        Raises:
            TooFewValidSamples: The demonstration never held the object (no Ω0 to refine).
        """
        models = {"Omega0": self.fit(self.demonstrate())}
        for i in range(1, rounds + 1):
            tilde, full = self.refine(models[f"Omega{i - 1}"])
            models[f"Omega{i}~"], models[f"Omega{i}"] = tilde, full
        return models

    def evaluate(self, model: ReliableGMR, *, augmented: bool = True, corrupt_finger: int | None = None) -> dict[str, float]:
        """Perturbation trial and the four metrics on samples within the model (Eq. 8).

        The perturbation signal and the sensor noise come from the lab's generator, or, with
        ``eval_seed`` set, from a fresh generator of that seed (the same for every call).

        Returns:
            ``rom_<group>`` (deg), ``time_in_fc`` (%), ``contact_error`` (sensor units),
            ``shakiness`` (deg/s), ``kept`` (fraction of samples within the model) and ``dropped``.
        """
        c = self.cfg
        rng = self.rng if self.eval_seed is None else np.random.default_rng(self.eval_seed)
        teacher = PerturbTeacher(self._steps(c.eval_duration), self.sim.control_dt, self.obj.perturbations, c.perturb_force,
                                 c.perturb_torque * self.obj.pitch_scale, rng, pitch_axis=self.obj.pitch_axis)
        corrupt = None if corrupt_finger is None else (corrupt_finger, c.corrupt_mean, c.corrupt_std)
        tr = self._run(ModelPolicy(model, augmented=augmented, sigma_floor=np.deg2rad(c.lambda_sigma_floor_deg), hold_steps=self._hold), teacher, c.eval_duration,
                       corrupt=corrupt, rng=rng)
        return trace_metrics(tr, c.beta)


def trace_metrics(tr: Trace, beta: float) -> dict[str, float]:
    """The paper's metrics of an evaluation trace (range, contact error and shakiness over the samples
    within the model; time in force closure over all samples, so losing the object counts).

    Shakiness differences and smooths the whole contiguous trace and averages over the steps
    between two samples within the model (see :func:`~softact.rigid.grasp.metrics.shakiness`).
    """
    keep = within_model(tr.lam, beta)
    sub = tr.subset(keep)
    rom = range_of_motion(sub.theta)
    out = {f"rom_{g}": float(v) for g, v in zip(GROUPS, rom)}
    out["time_in_fc"] = time_in_force_closure(tr.in_contact, tr.closed)
    out["contact_error"] = contact_error(sub.s, sub.s_hat)
    out["shakiness"] = shakiness(tr.theta, tr.sample_dt, keep=keep)
    out["kept"] = float(keep.mean())
    out["dropped"] = float(tr.dropped.any())
    return out
