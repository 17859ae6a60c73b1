"""Control loop of one trial: policies (model, replay, teleoperation), teachers, and the recorder.

A *policy* maps the sensed state to the controller targets ``(θ̂, ŝ, λ)``; a *teacher* produces the
external actions of the simulated human for each control period. :func:`run_episode` closes the
loop through :class:`~softact.rigid.grasp.controller.BlendedController` and a
:class:`~softact.rigid.grasp.sim.GraspSimulator`, and records samples every ``sample_dt``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from softact.rigid.grasp.controller import BlendedController, ControllerGains, blend_factor
from softact.rigid.grasp.force_closure import force_closure_lp
from softact.rigid.grasp.gmr import ReliableGMR
from softact.rigid.grasp.hand import ThreeDigitHand, force_motor_map
from softact.rigid.grasp.objects import GraspObject
from softact.rigid.grasp.sensing import contact_signature
from softact.rigid.grasp.sim import GraspSimulator, Observation, TeacherInput


class Policy(Protocol):
    """Targets for the controller from the current sensing."""

    def __call__(self, step: int, theta: np.ndarray, s: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Return ``(θ̂ (7,) rad, ŝ (3,) sensor units, λ in [0, 1])`` at control step ``step``."""
        ...


class Teacher(Protocol):
    """External actions of the simulated human."""

    def __call__(self, step: int, obs: Observation) -> TeacherInput:
        """Return the actions for control step ``step`` given the last observation."""
        ...


class ModelPolicy:
    """Execution of a learned model: reliability, projection, GMR, then λ from Eq. 8.

    Args:
        model: The fitted :class:`ReliableGMR`.
        augmented: Use the reliability α from ``s`` (True) or α = 1 always (the plain model).
        sigma_floor: Standard deviation added to every joint of ``Σ̂_θθ`` in Eq. 8, rad. The
            simulated θ–φ relation is nearly deterministic, so the conditional covariance alone
            would keep λ ≈ 0 for sub-degree errors; the floor plays the role of the encoder and
            tendon-slack noise of a real hand.
        hold_steps: Recompute the prediction every this many control steps (λ every step).
    """

    def __init__(self, model: ReliableGMR, augmented: bool = True, sigma_floor: float = 0.0, hold_steps: int = 1) -> None:
        self.model = model
        self.augmented = augmented
        self.floor = sigma_floor**2 * np.eye(model.n_theta)
        self.hold = max(1, int(hold_steps))
        self._last: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def __call__(self, step: int, theta: np.ndarray, s: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        if self._last is None or step % self.hold == 0:
            alpha = self.model.alpha_from_s(s) if self.augmented else np.ones(self.model.n_s)
            th_hat, s_hat, cov = self.model.predict(phi, alpha)
            nt = self.model.n_theta
            self._last = (th_hat, s_hat, cov[:nt, :nt] + self.floor)
        th_hat, s_hat, cov_th = self._last
        return th_hat, s_hat, blend_factor(th_hat, theta, cov_th)


class ReplayPolicy:
    """Self-demonstration: replay a recorded ``(θ, s)`` sequence as targets.

    Args:
        theta: ``(T, 7)`` target poses, rad.
        s: ``(T, 3)`` target pressures, sensor units.
        steps_per_sample: Control steps per recorded sample.
        sigma: Pose tolerance defining λ (Eq. 8 with ``Σ̂ = σ² I``), rad.
    """

    def __init__(self, theta: np.ndarray, s: np.ndarray, steps_per_sample: int, sigma: float) -> None:
        self.theta, self.s = np.asarray(theta), np.asarray(s)
        self.k = steps_per_sample
        self.cov = sigma**2 * np.eye(self.theta.shape[1])

    def __call__(self, step: int, theta: np.ndarray, s: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        i = min(step // self.k, self.theta.shape[0] - 1)
        return self.theta[i], self.s[i], blend_factor(self.theta[i], theta, self.cov)


class TeleopPolicy:
    """Teleoperated demonstration: position control toward a grasp pose with smooth hand tremor.

    Args:
        theta: ``(7,)`` commanded grasp pose, rad.
        jitter: Tremor amplitude per joint, rad.
        control_dt: Control period, s.
        rng: Random source of the tremor phases and frequencies.
    """

    def __init__(self, theta: np.ndarray, jitter: float, control_dt: float, rng: np.random.Generator) -> None:
        self.theta = np.asarray(theta, dtype=float)
        self.jitter = jitter
        self.dt = control_dt
        self.freq = rng.uniform(0.2, 1.0, size=(3, 7))
        self.phase = rng.uniform(0, 2 * np.pi, size=(3, 7))

    def __call__(self, step: int, theta: np.ndarray, s: np.ndarray, phi: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        t = step * self.dt
        tremor = np.sin(2 * np.pi * self.freq * t + self.phase).sum(axis=0) / np.sqrt(3.0)
        return self.theta + self.jitter * tremor, np.zeros(3), 0.0


def smooth_signal(rng: np.random.Generator, t: np.ndarray, dims: int, f_lo: float = 0.15, f_hi: float = 0.6, n: int = 3) -> np.ndarray:
    """Sum of ``n`` random sinusoids per dimension scaled to unit peak bound, ``(len(t), dims)``."""
    f = rng.uniform(f_lo, f_hi, size=(n, dims))
    ph = rng.uniform(0, 2 * np.pi, size=(n, dims))
    amp = rng.uniform(0.5, 1.0, size=(n, dims))
    sig = (amp[None] * np.sin(2 * np.pi * f[None] * t[:, None, None] + ph[None])).sum(axis=1)
    return sig / amp.sum(axis=0)[None]


class NoTeacher:
    """No external action (self-demonstration, demonstration)."""

    def __call__(self, step: int, obs: Observation) -> TeacherInput:
        return TeacherInput()


class CorrectionTeacher:
    """Tactile correction: the teacher moves the fingertips together and presses them on the object.

    The same smooth force ``F(t)`` acts on every fingertip (shifting the whole grasp within the
    hand's compliance) plus a press of each fingertip toward the object; the teacher's own finger
    touches each fingertip pad with the magnitude of the force applied there, which pollutes the
    taxels (so ``φ`` and ``s`` of this phase are unreliable).

    Args:
        steps: Number of control steps the teacher will act.
        control_dt: Control period, s.
        force: Amplitude of the common fingertip force, N.
        press: Pressing force of each fingertip toward the object, N.
        touch_gain: Teacher's pad contact force per newton applied, N/N.
        rng: Random source.
    """

    def __init__(self, steps: int, control_dt: float, force: float, press: float, touch_gain: float, rng: np.random.Generator) -> None:
        t = np.arange(steps) * control_dt
        self.common = force * smooth_signal(rng, t, 3)
        self.common[:, 2] *= 0.5
        self.press = press
        self.touch_gain = touch_gain
        d = rng.normal(size=(3, 3)) * 0.3 + np.array([0.2, 0.0, 1.0])
        self.touch_dir = d / np.linalg.norm(d, axis=1, keepdims=True)

    def __call__(self, step: int, obs: Observation) -> TeacherInput:
        i = min(step, self.common.shape[0] - 1)
        toward = obs.object_pos[None, :] - obs.tip_pos
        toward[:, 2] = 0.0
        toward /= np.maximum(np.linalg.norm(toward, axis=1, keepdims=True), 1e-9)
        tip = self.common[i][None, :] + self.press * toward
        return TeacherInput(tip_forces=tip, touch=self.touch_gain * np.linalg.norm(tip, axis=1), touch_dir=self.touch_dir)


class PerturbTeacher:
    """Evaluation: side-to-side sweeps (force along palm y) and pitching (torque about palm y).

    Args:
        steps: Control steps of the trial.
        control_dt: Control period, s.
        modes: ``("sweep", "pitch")`` or a subset.
        force: Sweep force amplitude, N.
        torque: Pitch torque amplitude, N·m.
        rng: Random source.
        pitch_axis: Axis of the pitching torque (palm frame).
    """

    def __init__(self, steps: int, control_dt: float, modes: tuple[str, ...], force: float, torque: float, rng: np.random.Generator,
                 pitch_axis: tuple[float, float, float] = (0.0, 1.0, 0.0)) -> None:
        t = np.arange(steps) * control_dt
        sig = smooth_signal(rng, t, 2, 0.2, 0.7)
        self.force = np.zeros((steps, 3))
        self.torque = np.zeros((steps, 3))
        if "sweep" in modes:
            self.force[:, 1] = force * sig[:, 0]
        if "pitch" in modes:
            axis = np.asarray(pitch_axis, dtype=float)
            self.torque = torque * sig[:, 1:2] * (axis / np.linalg.norm(axis))[None, :]

    def __call__(self, step: int, obs: Observation) -> TeacherInput:
        i = min(step, self.force.shape[0] - 1)
        return TeacherInput(object_force=self.force[i], object_torque=self.torque[i])


@dataclass
class Trace:
    """Samples of one trial (every ``sample_dt``)."""

    theta: np.ndarray
    """(N, 7) joint angles, rad."""
    s: np.ndarray
    """(N, 3) summed pressures, sensor units."""
    phi: np.ndarray
    """(N, 9) contact signatures (fingertip frames)."""
    theta_hat: np.ndarray
    """(N, 7) targets, rad."""
    s_hat: np.ndarray
    """(N, 3) target pressures."""
    lam: np.ndarray
    """(N,) blend factors."""
    in_contact: np.ndarray
    """(N, 3) sensed contact (s_j above the no-contact level)."""
    closed: np.ndarray
    """(N,) force closure of the sensed contacts (φ, θ)."""
    dropped: np.ndarray
    """(N,) object left the hand."""
    sample_dt: float

    def data(self) -> np.ndarray:
        """``(N, 19)`` rows ``[θ, s, φ]`` for model learning."""
        return np.hstack([self.theta, self.s, self.phi])

    def subset(self, mask: np.ndarray) -> Trace:
        """The samples where ``mask`` holds."""
        m = np.asarray(mask, dtype=bool)
        return Trace(self.theta[m], self.s[m], self.phi[m], self.theta_hat[m], self.s_hat[m], self.lam[m], self.in_contact[m], self.closed[m], self.dropped[m], self.sample_dt)

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays for ``save_npz_atomic``."""
        return {k: np.asarray(getattr(self, k)) for k in ("theta", "s", "phi", "theta_hat", "s_hat", "lam", "in_contact", "closed", "dropped", "sample_dt")}


def sensed_force_closure(hand: ThreeDigitHand, tip_pos: np.ndarray, tip_frames: np.ndarray, phi: np.ndarray, mu: float) -> bool:
    """``FC(φ, θ)``: force closure of contacts placed on the fingertip spheres along the sensed normals.

    Contact ``j`` sits at ``p_j + ρ R_j φ_j`` with inward object normal ``R_j φ_j`` (the direction
    the fingertip pushes), ``R_j`` the fingertip frame from the joint angles.
    """
    dirs = np.einsum("jkl,jl->jk", tip_frames, phi.reshape(3, 3))
    if np.any(np.linalg.norm(dirs, axis=1) < 1e-9):
        return False
    pts = tip_pos + hand.config.tip_radius * dirs
    return force_closure_lp(pts, dirs, mu, num_edges=6)[0]


def run_episode(
    sim: GraspSimulator,
    hand: ThreeDigitHand,
    obj: GraspObject,
    theta0: np.ndarray,
    object_pos: np.ndarray,
    policy: Policy,
    teacher: Teacher,
    *,
    duration: float,
    sample_dt: float,
    gains: ControllerGains,
    contact_level: float,
    fc_friction: float,
    rng: np.random.Generator,
    corrupt: tuple[int, float, float] | None = None,
    pre_grasp: tuple[np.ndarray, float] | None = None,
) -> Trace:
    """Run one closed-loop trial and record it.

    Args:
        sim: Simulator.
        hand: Hand kinematics (for the sensed force-closure test).
        obj: Object held.
        theta0: Initial joint angles, rad.
        object_pos: Initial object centre, m.
        policy: Target generator.
        teacher: External actions.
        duration: Trial length, s.
        sample_dt: Recording period, s (a multiple of the control period).
        gains: Controller gains.
        contact_level: Pressure above which a fingertip counts as touching, sensor units.
        fc_friction: Friction coefficient assumed by the force-closure test.
        rng: Random source of the simulator noise and of corrupted taxels.
        corrupt: ``(finger, mean, std)``: the controller sees that fingertip's taxels replaced by
            N(mean, std) noise (clipped at 0); the recorded trace keeps the intact readings, so the
            metrics measure the physical grasp.
        pre_grasp: ``(θ_target rad, seconds)``: close the hand by position control toward
            ``θ_target`` before the recorded trial starts (the teleoperated grasp acquisition).

    Returns:
        The recorded :class:`Trace`.
    """
    obs = sim.reset(obj, theta0, object_pos, rng)
    ctl = BlendedController(gains, force_motor_map(), sim.control_dt)
    if pre_grasp is not None:
        for _ in range(int(round(pre_grasp[1] / sim.control_dt))):
            obs = sim.step(ctl(pre_grasp[0], np.zeros(3), obs.theta, np.zeros(3), 0.0))
        ctl.reset()
    normals = sim.normals  # type: ignore[attr-defined]
    steps = int(round(duration / sim.control_dt))
    every = max(1, int(round(sample_dt / sim.control_dt)))
    rec: dict[str, list] = {k: [] for k in ("theta", "s", "phi", "theta_hat", "s_hat", "lam", "in_contact", "closed", "dropped")}
    for k in range(steps):
        s_true, phi_true = contact_signature(obs.taxels, normals)
        s, phi = s_true, phi_true
        if corrupt is not None:
            taxels = obs.taxels.copy()
            taxels[corrupt[0]] = np.maximum(rng.normal(corrupt[1], corrupt[2], size=taxels.shape[1]), 0.0)
            s, phi = contact_signature(taxels, normals)
        th_hat, s_hat, lam = policy(k, obs.theta, s, phi)
        if k % every == 0:
            # The controller sees (s, φ); the recorded trace and its metrics use the intact sensors.
            rec["theta"].append(obs.theta)
            rec["s"].append(s_true)
            rec["phi"].append(phi_true)
            rec["theta_hat"].append(th_hat)
            rec["s_hat"].append(s_hat)
            rec["lam"].append(lam)
            touching = s_true > contact_level
            rec["in_contact"].append(touching)
            rec["closed"].append(bool(touching.all()) and sensed_force_closure(hand, obs.tip_pos, obs.tip_frames, phi_true, fc_friction))
            rec["dropped"].append(obs.dropped)
        u = ctl(th_hat, s_hat, obs.theta, s, lam)
        obs = sim.step(u, teacher(k, obs))
    arr = {k: np.asarray(v) for k, v in rec.items()}
    return Trace(arr["theta"], arr["s"], arr["phi"], arr["theta_hat"], arr["s_hat"], arr["lam"].astype(float), arr["in_contact"], arr["closed"], arr["dropped"], sample_dt)
