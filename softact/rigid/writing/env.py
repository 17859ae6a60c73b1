"""The tactile in-hand writing environment (batched, gymnasium-style ``reset`` / ``step``).

``WritingVecEnv`` runs ``num_envs`` scenes of :class:`sim.WritingSim` in lock-step and resets
finished ones in the same step (the final observation goes to ``info["final_obs"]``).
``WritingEnv`` wraps one scene as a ``gymnasium.Env``.

Per step: the action ``a ∈ [−1, 1]⁶`` moves the joint targets by ``a·v_max·dt`` (clipped to the
limits); the wrist controller picks a wrist velocity from the previous estimate; the simulator
advances ``control_dt``; the tactile pads are processed; the extrinsic estimator updates; the
reward is computed from simulator truth; the observation is built from observable quantities
and the estimator only (never the true ``p_obj``, ``x_ext`` or ``f_ext``).

Observation (29 values, lengths in cm, forces in N): ``x_fg`` (6, joints normalised to [0, 1]),
next target (the one the next action is scored on) minus the reference point (2), its velocity
(2, cm/s), pad contact positions relative
to the wrist (9), pad force magnitudes (3), estimated ``p_obj`` (3), estimated ``x_ext`` relative
to the wrist (3), estimated ``f_ext`` (1). The reference point is the estimated tip (full
method) or the wrist axis; variants without extrinsic perception get zeros in the last 7 slots.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softact.config import require
from softact.rigid.writing.calibration import load_calibration
from softact.rigid.writing.estimator import Estimate, EstimatorConfig, ExtrinsicEstimator
from softact.rigid.writing.hand import HandConfig
from softact.rigid.writing.newton_sim import NewtonSimConfig
from softact.rigid.writing.rewards import reward_terms, total_reward
from softact.rigid.writing.sim import GRAVITY, RandomisationConfig, SimConfig, WritingSim
from softact.rigid.writing.tactile import TactileConfig, TactileFrame, TactileProcessor
from softact.rigid.writing.trajectories import SHAPES, target_sequence
from softact.rigid.writing.wrist import WristConfig, WristForceSensor, planar_velocity, vertical_velocity

log = logging.getLogger(__name__)

Variant = Literal["full", "compliant_sp", "raw_sp"]
Backend = Literal["numpy", "newton"]
OBS_DIM = 29
ACT_DIM = 6
_LEN = 0.01  # observation length unit (m)


@dataclass(kw_only=True, frozen=True)
class WritingEnvConfig:
    """Everything that defines the writing task."""

    num_envs: int = 12
    """Scenes simulated in lock-step."""
    backend: Backend = "numpy"
    """Simulator: ``numpy`` (:class:`sim.WritingSim`) or ``newton`` (:class:`newton_sim.NewtonWritingSim`,
    Newton with SolverMuJoCo on MuJoCo's CPU backend)."""
    variant: Variant = "full"
    """``full`` (compliant wrist on estimated f_ext, wrist translation, estimator in the observation),
    ``compliant_sp`` (compliant wrist on the wrist force sensor, no extrinsic perception) or
    ``raw_sp`` (wrist fixed, no extrinsic perception)."""
    control_dt: float = 0.05
    """Policy step, s."""
    episode_steps: int = 140
    """Policy steps per episode (truncation)."""
    shapes: tuple[str, ...] = SHAPES
    """Target shapes drawn per episode."""
    size_range: tuple[float, float] = (0.003, 0.006)
    """Shape size range, m."""
    reward_length_unit: float = 1e-3
    """Metres per unit of distance inside r_pos and r_height (see :mod:`rewards`)."""
    drop_steps: int = 10
    """Consecutive steps with no pad contact after which the pen counts as dropped (terminated)."""
    calibration_file: str | None = None
    """Optional taxel calibration JSON applied to the simulated readings."""
    hand: HandConfig = field(default_factory=HandConfig)
    """Hand geometry and joint gains."""
    tactile: TactileConfig = field(default_factory=TactileConfig)
    """Pads and taxels."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Physics."""
    newton: NewtonSimConfig = field(default_factory=NewtonSimConfig)
    """Settings of the Newton backend (used when ``backend == "newton"``)."""
    randomisation: RandomisationConfig = field(default_factory=RandomisationConfig)
    """Domain randomisation ranges."""
    wrist: WristConfig = field(default_factory=WristConfig)
    """Wrist controller."""
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    """Extrinsic contact estimator."""

    def __post_init__(self) -> None:
        require(self.num_envs >= 1, "num_envs", f"must be >= 1, got {self.num_envs}")
        require(self.backend in ("numpy", "newton"), "backend", f"must be 'numpy' or 'newton', got {self.backend!r}")
        require(self.control_dt >= self.physics_dt, "control_dt", f"must be >= the physics step ({self.physics_dt} s), got {self.control_dt}")
        require(self.episode_steps >= 1, "episode_steps", f"must be >= 1, got {self.episode_steps}")
        require(len(self.shapes) >= 1 and all(s in SHAPES for s in self.shapes), "shapes", f"must be a non-empty subset of {SHAPES}, got {self.shapes}")
        require(0 < self.size_range[0] <= self.size_range[1], "size_range", f"must be 0 < low <= high m, got {self.size_range}")
        require(self.reward_length_unit > 0, "reward_length_unit", f"must be > 0 m, got {self.reward_length_unit}")
        require(self.drop_steps >= 1, "drop_steps", f"must be >= 1, got {self.drop_steps}")


    @property
    def physics_dt(self) -> float:
        """Physics step of the selected backend, s."""
        return self.newton.dt if self.backend == "newton" else self.sim.dt


@dataclass
class StepRecord:
    """What one step exposes for evaluation (truth and estimates), each with leading ``(E,)``."""

    tip_true: np.ndarray
    tip_force_true: np.ndarray
    axis_true: np.ndarray
    estimate: Estimate
    target: np.ndarray
    wrist: np.ndarray
    frame: TactileFrame
    terms: dict[str, np.ndarray]


class WritingVecEnv:
    """Batched writing environment with same-step autoreset.

    Args:
        cfg: Task definition.
        shape: Force every episode to this shape (evaluation), or None to draw from ``cfg.shapes``.
    """

    observation_dim = OBS_DIM
    action_dim = ACT_DIM

    def __init__(self, cfg: WritingEnvConfig, shape: str | None = None) -> None:
        self.cfg = cfg
        self.num_envs = cfg.num_envs
        self.fixed_shape = shape
        E = cfg.num_envs
        calib = load_calibration(cfg.calibration_file) if cfg.calibration_file else None
        if cfg.backend == "newton":
            from softact.rigid.writing.newton_sim import NewtonWritingSim

            self.sim: WritingSim | NewtonWritingSim = NewtonWritingSim(E, cfg.hand, cfg.tactile, cfg.sim, cfg.randomisation, cfg.newton)
        else:
            self.sim = WritingSim(E, cfg.hand, cfg.tactile, cfg.sim, cfg.randomisation)
        self.proc = TactileProcessor(cfg.tactile, (E, 3), calibration=calib)
        est_cfg = cfg.estimator
        if est_cfg.pd_position_delay is None:
            est_cfg = dataclasses.replace(est_cfg, pd_position_delay=cfg.newton.dt if cfg.backend == "newton" else 0.0)
        if est_cfg.lever_depth is None:
            est_cfg = dataclasses.replace(est_cfg, lever_depth=cfg.tactile.taxel_radius if cfg.backend == "newton" else 0.0)
        self.est = ExtrinsicEstimator(est_cfg, cfg.hand, E, cfg.tactile.taxel_radius, cfg.sim.plane_height)
        self.ft = WristForceSensor(cfg.wrist, E)
        self.rng = np.random.default_rng(0)
        self.t = np.zeros(E, dtype=np.int64)
        self.no_contact = np.zeros(E, dtype=np.int64)
        self.touched = np.zeros(E, dtype=bool)
        """Where the wrist's force reading has reached ``wrist.touch_force`` in the current episode."""
        n = cfg.episode_steps + 1
        self.targets = np.zeros((E, n, 2))
        self.target_vel = np.zeros((E, n, 2))
        self.shape_names = [""] * E
        self.prev_action = np.zeros((E, ACT_DIM))
        self.last: StepRecord | None = None
        self._estimate: Estimate | None = None
        self._frame: TactileFrame | None = None

    # ---------------------------------------------------------------- helpers
    def _new_episodes(self, mask: np.ndarray) -> None:
        cfg = self.cfg
        self.sim.reset(self.rng, mask)
        self.proc.reset(mask)
        self.est.reset(mask)
        self.ft.reset(mask)
        self.t[mask] = 0
        self.no_contact[mask] = 0
        self.touched[mask] = False
        self.prev_action[mask] = 0.0
        truth = self.sim.ground_truth()
        for e in np.flatnonzero(mask):
            name = self.fixed_shape or cfg.shapes[int(self.rng.integers(len(cfg.shapes)))]
            size = float(self.rng.uniform(*cfg.size_range))
            rot = float(self.rng.uniform(0, 2 * np.pi)) if self.fixed_shape is None else 0.0
            x, v = target_sequence(name, cfg.episode_steps, size, cfg.control_dt, rot)
            self.targets[e] = x + truth.tip[e, :2]
            self.target_vel[e] = v
            self.shape_names[e] = name
        frame, est = self._sense(mask, tare=mask)
        self._frame = frame if self._frame is None else _merge_frame(self._frame, frame, mask)
        self._estimate = est if self._estimate is None else _merge_est(self._estimate, est, mask)

    def _sense(self, mask: np.ndarray | None, tare: np.ndarray | None = None) -> tuple[TactileFrame, Estimate]:
        pose = self.sim.pose()
        pos, nrm = self.sim.taxel_world(pose)
        frame = self.proc.process(self.sim.readings, pos, nrm, mask=mask)
        s = self.sim.state
        est = self.est.update(frame, pose, s.q, s.qd, s.q_target, mask=mask, tare=tare, qdd=s.qdd)
        return frame, est

    def _obs(self) -> np.ndarray:
        assert self._frame is not None and self._estimate is not None
        cfg, s, fr, est = self.cfg, self.sim.state, self._frame, self._estimate
        E = self.num_envs
        lo, hi = cfg.hand.lower, cfg.hand.upper
        x_fg = ((s.q - lo) / (hi - lo)).reshape(E, 6)
        # The target the next action will be scored against.
        idx = np.minimum(self.t + 1, cfg.episode_steps)
        tg = self.targets[np.arange(E), idx]
        vtg = self.target_vel[np.arange(E), idx]
        perceive = cfg.variant == "full"
        ref = est.x_ext[:, :2] if perceive else s.wrist[:, :2]
        rel_int = np.where(fr.valid[..., None], fr.position - s.wrist[:, None], 0.0).reshape(E, 9)
        parts = [x_fg, (tg - ref) / _LEN, vtg / _LEN, rel_int / _LEN, fr.magnitude]
        if perceive:
            parts += [est.p_obj, (est.x_ext - s.wrist) / _LEN, est.f_ext[:, None]]
        else:
            parts.append(np.zeros((E, 7)))
        return np.concatenate(parts, axis=-1).astype(np.float32)

    # -------------------------------------------------------------------- API
    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start new episodes in every scene; returns ``(obs (E, 29), info)``."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._frame = None
        self._estimate = None
        self._new_episodes(np.ones(self.num_envs, bool))
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Advance one policy step.

        Args:
            action: ``(E, 6)`` in [−1, 1] (clipped).

        Returns:
            ``(obs (E, 29), reward (E,), terminated (E,), truncated (E,), info)``; ``info`` holds
            ``terms`` (reward terms), ``drop_penalty`` (``(E,)``, the unplayed steps charged
            to a dropped pen, included in ``reward``), ``final_obs`` (``(E, 29)``, valid where an
            episode ended; non-finite entries of terminated scenes are set to 0) and ``record`` (a :class:`StepRecord` of this step before any reset).
        """
        cfg, sim = self.cfg, self.sim
        E = self.num_envs
        a = np.clip(np.asarray(action, float).reshape(E, ACT_DIM), -1.0, 1.0)
        target = sim.state.q_target + a.reshape(E, 3, 2) * cfg.hand.v_max * cfg.control_dt
        sim.set_targets(target)
        assert self._estimate is not None
        est_prev = self._estimate
        v = np.zeros((E, 3))
        if cfg.variant == "full":
            self.touched |= est_prev.f_ext >= cfg.wrist.touch_force
            v[:, 2] = vertical_velocity(cfg.wrist, est_prev.f_ext, self.touched)
            idx = np.minimum(self.t + 1, cfg.episode_steps)
            v[:, :2] = planar_velocity(cfg.wrist, sim.state.wrist[:, :2], self.targets[np.arange(E), idx], self.target_vel[np.arange(E), idx], est_prev.x_ext[:, :2])
        elif cfg.variant == "compliant_sp":
            self.touched |= self.ft.value >= cfg.wrist.touch_force
            v[:, 2] = vertical_velocity(cfg.wrist, self.ft.value, self.touched)
        sim.set_wrist_velocity(v)
        sim.advance(cfg.control_dt)
        truth = sim.ground_truth()
        if cfg.variant == "compliant_sp":
            pad_z = truth.finger_force[..., 2].sum(-1)
            self.ft.update(sim.params.mass * GRAVITY - pad_z, cfg.control_dt, self.rng)
        frame, est = self._sense(None)
        self._frame, self._estimate = frame, est
        self.t += 1
        idx = np.minimum(self.t, cfg.episode_steps)
        tg = self.targets[np.arange(E), idx]
        terms = reward_terms(truth.tip, tg, cfg.sim.plane_height, a, self.prev_action, frame.magnitude, frame.in_contact, truth.tip_force,
                             f_th=cfg.wrist.force_target, length_unit=cfg.reward_length_unit)
        reward = total_reward(terms)
        self.prev_action = a
        self.no_contact = np.where(frame.in_contact.any(-1), 0, self.no_contact + 1)
        s = sim.state
        far = np.linalg.norm(s.pen_c[:, :2] - s.wrist[:, :2], axis=-1) > 0.03
        bad = ~np.isfinite(s.pen_c).all(-1) | ~np.isfinite(reward)
        terminated = (self.no_contact >= cfg.drop_steps) | far | bad
        truncated = (self.t >= cfg.episode_steps) & ~terminated
        # Every step's reward is negative (even perfect tracking scores −0.954 + 0.5), so ending
        # early would pay. A dropped pen is therefore charged the steps it leaves unplayed at the
        # reward of the dropped state (r_con = −0.5, no tip force, the current position terms),
        # undiscounted: against PPO's γ-discounted sum r(1 − γⁿ)/(1 − γ) it overcharges by up to
        # ~1.8× (γ = 0.99, n = 130); kept as the shipped policies were trained on it.
        absorbing = terms["pos"] + terms["height"] + terms["time"] - 0.5 + 0.08 * -cfg.wrist.force_target
        absorbing = np.where(np.isfinite(absorbing), absorbing, -2.0)
        drop_penalty = np.where(terminated, absorbing * (cfg.episode_steps - self.t), 0.0)
        reward = np.where(np.isfinite(reward), reward, -2.0) + drop_penalty
        self.last = StepRecord(tip_true=truth.tip.copy(), tip_force_true=truth.tip_force.copy(), axis_true=truth.pen_axis.copy(), estimate=est,
                               target=tg.copy(), wrist=s.wrist.copy(), frame=frame, terms=terms)
        obs = self._obs()
        final_obs = obs.copy()
        # A terminated scene is not bootstrapped from, but its final observation may be non-finite
        # (a diverged state); zero those entries so no consumer multiplies NaN by a 0 mask.
        final_obs[terminated] = np.nan_to_num(final_obs[terminated], nan=0.0, posinf=0.0, neginf=0.0)
        info: dict[str, Any] = {"terms": terms, "drop_penalty": drop_penalty, "record": self.last, "final_obs": final_obs}
        done = terminated | truncated
        if bad.any():
            log.warning("resetting %d scene(s) with a non-finite state", int(bad.sum()))
        if done.any():
            self._new_episodes(done)
            obs = self._obs()
        return obs, reward.astype(np.float32), terminated, truncated, info


def _merge_frame(old: TactileFrame, new: TactileFrame, mask: np.ndarray) -> TactileFrame:
    pick = lambda a, b: np.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), b, a)  # noqa: E731
    return TactileFrame(*(pick(getattr(old, f), getattr(new, f)) for f in ("position", "force", "magnitude", "in_contact", "valid", "active", "pressure_centre")))


def _merge_est(old: Estimate, new: Estimate, mask: np.ndarray) -> Estimate:
    pick = lambda a, b: np.where(mask.reshape(mask.shape + (1,) * (a.ndim - 1)), b, a)  # noqa: E731
    return Estimate(*(pick(getattr(old, f), getattr(new, f)) for f in ("p_obj", "x_ext", "f_ext", "in_contact", "pad_force", "x_valid")))


class WritingEnv(gym.Env):
    """One writing scene as a ``gymnasium.Env`` (observation ``Box(29)``, action ``Box(−1, 1, (6,))``).

    ``step`` returns the episode's last observation when it ends; call ``reset`` to start the
    next one (as gymnasium expects). For training, prefer the batched :class:`WritingVecEnv`.

    Args:
        cfg: Task (``num_envs`` is forced to 1). shape: Fixed target shape or None.
    """

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(self, cfg: WritingEnvConfig | None = None, shape: str | None = None) -> None:
        self._vec = WritingVecEnv(dataclasses.replace(cfg or WritingEnvConfig(), num_envs=1), shape=shape)
        self.observation_space = spaces.Box(-np.inf, np.inf, (OBS_DIM,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (ACT_DIM,), np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode; ``seed`` reseeds the scene's generator."""
        obs, info = self._vec.reset(seed=seed)
        return obs[0], info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One policy step; ``info["terms"]`` holds the reward terms."""
        obs, r, te, tr, info = self._vec.step(np.asarray(action, float)[None])
        terms = {k: float(v[0]) for k, v in info["terms"].items()}
        out = info["final_obs"][0] if (te[0] or tr[0]) else obs[0]
        return out, float(r[0]), bool(te[0]), bool(tr[0]), {"terms": terms}
