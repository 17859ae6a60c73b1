"""A light-weight rigid-hand grasp simulator (penalty contacts, NumPy), behind :class:`GraspSimulator`.

**This is not Newton.** The study runs on :class:`~softact.rigid.grasp.newton_sim.NewtonGraspSim`;
this module is the documented fast stand-in behind the same :class:`GraspSimulator` protocol
(``reset``, ``step``) that the unit tests of the learning loop use (see ``docs/grasp.md``).

Model (SI units):

* Hand: :class:`~softact.rigid.grasp.hand.ThreeDigitHand`; joints are first-order (overdamped)
  ``b θ̇ = τ_motor + Jᵀ f_contact + τ_teacher + τ_limits`` with ``τ_motor = clip(g_m u)``; the
  tendon-like compliance is the finite gain of the controller itself.
* Object: one rigid body (mass, principal inertia, optional gravity, linear/angular drag), integrated by
  semi-implicit Euler.
* Contact: fingertip sphere vs. object signed distance; normal force ``k δ + c δ̇`` (``δ`` the
  penetration), Coulomb friction by a tangential spring–damper with slip at ``μ f_n``.
* Taxels: each fingertip taxel responds ``g_s f_n exp(κ (r_i·c − 1)) / W₀`` to a contact seen in
  direction ``c`` (fingertip frame), plus the teacher's touch through the same kernel, plus
  Gaussian noise clipped at 0. ``W₀`` normalises a central contact to ``s = g_s f_n``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from softact.config import require
from softact.rigid.grasp.hand import ThreeDigitHand
from softact.rigid.grasp.objects import GraspObject
from softact.rigid.grasp.sensing import taxel_normals


@dataclass(kw_only=True, frozen=True)
class SimConfig:
    """Physics and sensor parameters of :class:`PenaltyGraspSim`."""

    dt: float = 0.002
    """Physics step, s."""
    control_dt: float = 0.01
    """Control period (one ``step`` call), s; a multiple of ``dt``."""
    contact_stiffness: float = 1500.0
    """Normal contact stiffness, N/m."""
    contact_damping: float = 4.0
    """Normal contact damping, N·s/m."""
    friction: float = 1.0
    """Coulomb friction coefficient of the fingertip pads."""
    tangential_stiffness: float = 800.0
    """Stick-spring stiffness of friction, N/m."""
    tangential_damping: float = 2.0
    """Stick damping of friction, N·s/m."""
    joint_damping: float = 0.1
    """Viscous joint damping b, N·m·s/rad."""
    motor_gain: float = 8.7e-5
    """Torque per motor command unit, N·m (60 units/deg → ≈ 0.3 N·m/rad position stiffness)."""
    torque_limit: float = 0.12
    """Motor torque bound, N·m."""
    limit_stiffness: float = 2.0
    """Joint-limit penalty stiffness, N·m/rad."""
    object_linear_drag: float = 0.3
    """Object linear drag, N·s/m."""
    object_angular_drag: float = 5e-4
    """Object angular drag, N·m·s/rad."""
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    """Gravity in the palm frame, m/s² (palm up: the fingertips' friction carries the object's
    weight; the palm has no collision shape, so an object that slips falls through it)."""
    num_taxels: int = 12
    """Taxels per fingertip."""
    sensor_gain: float = 20.0
    """Summed taxel response per newton of central normal force, sensor units/N."""
    taxel_kernel: float = 4.0
    """Sharpness κ of the taxel response around the contact direction."""
    taxel_noise_mean: float = 0.03
    """Mean of the per-taxel no-contact noise, sensor units."""
    taxel_noise_std: float = 0.03
    """Standard deviation of the per-taxel noise, sensor units."""
    drop_distance: float = 0.04
    """The object counts as dropped once its centre moved this far from the start, m."""

    def __post_init__(self) -> None:
        require(self.dt > 0, "dt", f"must be > 0 s, got {self.dt}")
        ratio = self.control_dt / self.dt
        require(abs(ratio - round(ratio)) < 1e-9 and ratio >= 1, "control_dt", f"must be a positive multiple of dt={self.dt} s, got {self.control_dt}")
        for name in ("contact_stiffness", "joint_damping", "motor_gain", "torque_limit", "sensor_gain", "drop_distance"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        for name in ("contact_damping", "friction", "tangential_stiffness", "tangential_damping", "limit_stiffness", "object_linear_drag", "object_angular_drag", "taxel_kernel", "taxel_noise_mean", "taxel_noise_std"):
            require(getattr(self, name) >= 0, name, f"must be >= 0, got {getattr(self, name)}")
        require(self.num_taxels >= 3, "num_taxels", f"must be >= 3, got {self.num_taxels}")


@dataclass
class Observation:
    """What the hand (and, for metrics, the experimenter) sees after a control period."""

    theta: np.ndarray
    """(7,) joint angles, rad."""
    theta_dot: np.ndarray
    """(7,) joint speeds, rad/s."""
    taxels: np.ndarray
    """(3, N_tax) taxel responses, sensor units."""
    tip_pos: np.ndarray
    """(3, 3) fingertip centres, m."""
    tip_frames: np.ndarray
    """(3, 3, 3) fingertip rotation matrices (columns x, y, z)."""
    in_contact: np.ndarray
    """(3,) ground-truth contact flags (for metrics only)."""
    object_pos: np.ndarray
    """(3,) object centre, m."""
    object_rot: np.ndarray
    """(3, 3) object orientation."""
    dropped: bool = False
    """Whether the object left the hand."""


@dataclass
class TeacherInput:
    """External actions during one control period (all optional, zero by default)."""

    object_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Force on the object centre, N."""
    object_torque: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Torque on the object, N·m."""
    tip_forces: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    """(3, 3) forces the teacher applies on each fingertip, N (mapped to joint torques)."""
    touch: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """(3,) normal force of the teacher's own finger on each fingertip's taxel pad, N."""
    touch_dir: np.ndarray = field(default_factory=lambda: np.tile(np.array([0.5, 0.0, 0.866]), (3, 1)))
    """(3, 3) unit direction of the teacher's touch in each fingertip frame."""


class GraspSimulator(Protocol):
    """What the learning loop needs from a simulator (:class:`PenaltyGraspSim`, ``NewtonGraspSim``)."""

    control_dt: float

    def reset(self, obj: GraspObject, theta: np.ndarray, object_pos: np.ndarray, rng: np.random.Generator) -> Observation:
        """Place the hand at ``theta`` (rad) and the object (upright) at ``object_pos`` (m)."""
        ...

    def step(self, u: np.ndarray, teacher: TeacherInput | None = None) -> Observation:
        """Apply motor command ``u`` (7,) for one control period and return the observation."""
        ...


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of ``(..., 3)`` arrays (cheaper than ``np.cross`` for tiny inputs)."""
    return np.stack([a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1], a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2], a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]], axis=-1)


def _rodrigues(w: np.ndarray) -> np.ndarray:
    ang = float(np.linalg.norm(w))
    if ang < 1e-12:
        return np.eye(3)
    k = w / ang
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(ang) * kx + (1 - np.cos(ang)) * kx @ kx


class PenaltyGraspSim:
    """NumPy penalty-contact simulator of the three-digit hand holding one object.

    Args:
        config: Physics and sensor parameters.
        hand: Hand kinematics; default geometry if None.
    """

    def __init__(self, config: SimConfig | None = None, hand: ThreeDigitHand | None = None) -> None:
        self.config = config or SimConfig()
        self.hand = hand or ThreeDigitHand()
        self.control_dt = self.config.control_dt
        self.normals = taxel_normals(self.config.num_taxels)
        k = self.config.taxel_kernel
        axis = np.array([np.cos(np.deg2rad(60.0)), 0.0, np.sin(np.deg2rad(60.0))])
        self._w0 = float(np.exp(k * (self.normals @ axis - 1.0)).sum())
        self._substeps = int(round(self.config.control_dt / self.config.dt))

    def reset(self, obj: GraspObject, theta: np.ndarray, object_pos: np.ndarray, rng: np.random.Generator) -> Observation:
        """Start an episode (object at rest, upright, frictional springs relaxed)."""
        self.obj = obj
        self.rng = rng
        self.theta = np.clip(np.asarray(theta, dtype=float).copy(), self.hand.lower, self.hand.upper)
        self.theta_dot = np.zeros(7)
        self.x = np.asarray(object_pos, dtype=float).copy()
        self.x0 = self.x.copy()
        self.R = np.eye(3)
        self.v = np.zeros(3)
        self.w = np.zeros(3)
        self.inertia = obj.inertia()
        self.xi = np.zeros((3, 3))
        self.fn = np.zeros(3)
        self.cdir = np.tile(np.array([1.0, 0.0, 0.0]), (3, 1))
        self.dropped = False
        self._contact_forces()
        return self._observe(TeacherInput())

    def _contact_forces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Contact forces on the object (3,3), their points (3,3), tip Jacobians, tip frames."""
        c = self.config
        pos, frames, jac = self.hand.fingertips(self.theta)
        rho = self.hand.config.tip_radius
        p_local = (pos - self.x) @ self.R
        sdf, n_local = self.obj.closest(p_local)
        n = n_local @ self.R.T
        pen = rho - sdf
        cpt = pos - rho * n
        arm = cpt - self.x
        v_obj = self.v + _cross(self.w[None, :], arm)
        v_tip = np.einsum("jkt,t->jk", jac, self.theta_dot)
        v_rel = v_obj - v_tip
        vn = np.einsum("jk,jk->j", v_rel, n)
        contact = pen > 0
        fn = np.where(contact, np.maximum(c.contact_stiffness * pen + c.contact_damping * vn, 0.0), 0.0)
        vt = v_rel - vn[:, None] * n
        xi = self.xi + vt * c.dt
        xi -= np.einsum("jk,jk->j", xi, n)[:, None] * n
        ft = -c.tangential_stiffness * xi - c.tangential_damping * vt
        ftn = np.linalg.norm(ft, axis=1)
        lim = c.friction * fn
        slip = ftn > lim
        scale = np.where(slip, lim / np.maximum(ftn, 1e-12), 1.0)
        ft = ft * scale[:, None]
        xi = np.where(slip[:, None], -ft / max(c.tangential_stiffness, 1e-12), xi)
        xi[~contact] = 0.0
        ft[~contact] = 0.0
        self.xi = xi
        self.fn = fn
        self.cdir = np.einsum("jkl,jk->jl", frames, -n)
        f_obj = -fn[:, None] * n + ft
        return f_obj, arm, jac, frames

    def step(self, u: np.ndarray, teacher: TeacherInput | None = None) -> Observation:
        """Advance one control period with motor command ``u`` (7,) held constant."""
        c = self.config
        t_in = teacher or TeacherInput()
        tau_motor = np.clip(c.motor_gain * np.asarray(u, dtype=float), -c.torque_limit, c.torque_limit)
        g = np.asarray(c.gravity)
        m = self.obj.mass
        for _ in range(self._substeps):
            f_obj, arm, jac, _ = self._contact_forces()
            force = f_obj.sum(axis=0) + m * g + t_in.object_force - c.object_linear_drag * self.v
            torque = _cross(arm, f_obj).sum(axis=0) + t_in.object_torque - c.object_angular_drag * self.w
            self.v = self.v + force / m * c.dt
            self.w = self.w + self.R @ ((self.R.T @ torque) / self.inertia) * c.dt
            self.x = self.x + self.v * c.dt
            self.R = _rodrigues(self.w * c.dt) @ self.R
            tau = tau_motor + np.einsum("jkt,jk->t", jac, -f_obj + t_in.tip_forces)
            tau += c.limit_stiffness * (np.maximum(self.hand.lower - self.theta, 0) - np.maximum(self.theta - self.hand.upper, 0))
            self.theta_dot = tau / c.joint_damping
            self.theta = self.theta + self.theta_dot * c.dt
        u_, s_, vt_ = np.linalg.svd(self.R)
        self.R = u_ @ vt_
        if np.linalg.norm(self.x - self.x0) > c.drop_distance or not np.all(np.isfinite(self.x)):
            self.dropped = True
        return self._observe(t_in)

    def _observe(self, t_in: TeacherInput) -> Observation:
        c = self.config
        pos, frames, _ = self.hand.fingertips(self.theta)
        k = c.taxel_kernel
        resp = np.exp(k * (self.cdir @ self.normals.T - 1.0)) / self._w0  # (3, N_tax)
        touch_dir = t_in.touch_dir / np.linalg.norm(t_in.touch_dir, axis=1, keepdims=True)
        touch = np.exp(k * (touch_dir @ self.normals.T - 1.0)) / self._w0
        p = c.sensor_gain * (self.fn[:, None] * resp + np.asarray(t_in.touch)[:, None] * touch)
        p = p + self.rng.normal(c.taxel_noise_mean, c.taxel_noise_std, size=p.shape)
        return Observation(
            theta=self.theta.copy(), theta_dot=self.theta_dot.copy(), taxels=np.maximum(p, 0.0),
            tip_pos=pos, tip_frames=frames, in_contact=self.fn > 0, object_pos=self.x.copy(),
            object_rot=self.R.copy(), dropped=self.dropped,
        )
