"""Quasi-static fingertip contact model and task-success test on the spine hand (issue 7).

The FEM simulator costs 0.1–0.3 s per 1 ms step on the project's CPU, so the study's success
tests use this model of the quasi-static spine hand (:class:`~softact.hands.QuasiStaticSpineHand`)
against the task's rigid object, whose pose follows the demonstration. Per frame ``t`` and robot
finger ``i`` (world frame, SI units):

1. **Pad.** The fingertip is a sphere of radius ``r = tip_radius`` (8 mm, the FEM finger's radius
   and domed tip) whose centre lies ``r`` behind the fingertip point along the last capsule's
   axis (for the default hand, whose tip point is 8 mm beyond the spine, that is the spine's end).
   ``c_i`` is the centre the commanded actuation reaches in free space.
2. **Contact.** ``s_i = sdf(c_i)`` in the object frame; the finger touches when ``s_i < r``, with
   penetration ``d_i = r − s_i``, outward object normal ``n_i = ∇sdf(c_i)`` and contact point
   ``p_i = c_i − s_i n_i`` (the surface point nearest the centre).
3. **Normal force.** The finger is blocked by the surface. Its Cartesian compliance at the pad
   centre is ``C_i = J_θ K⁻¹ J_θᵀ`` (m/N), with ``J_θ = ∂c/∂θ = k ∂c/∂τ`` from the
   :class:`~softact.hands.SoftHandModel` Jacobian (the spine's joint angle is ``θ = τ / k``) and
   ``K = k I`` (k = 0.2 N·m/rad per bending axis). In series with a linear pad stiffness
   ``k_pad`` (the soft cap; the spine alone is rigid along a straight finger's axis), the force
   that pushes the pad back onto the surface is ``N_i = d_i / (n_iᵀ C_i n_i + 1/k_pad)`` along
   ``n_i`` (on the finger; ``−N_i n_i`` on the object). This is the linearised, frictionless
   answer: the smallest-energy deflection ``Δ = λ C n`` with ``nᵀΔ = d``.
4. **Holding.** The contacts can resist the task wrench ``w`` (object gravity and inertia, plus
   the socket torque of the bulb twist) when some contact forces inside linearised friction cones
   (``pyramid_edges`` edges on the Coulomb cone μ = 0.6, so the pyramid is inscribed) with normal
   components ``0 ≤ f_i·(−n_i) ≤ N_i`` balance it. :func:`~softact.study.hold.wrench_margin` solves the LP
   ``max s  s.t.  G f = s w`` over these forces (HiGHS via :func:`scipy.optimize.linprog`); the
   grasp holds at frame ``t`` when ``s ≥ 1``. Bounding each normal force by the squeeze the
   finger can give (rather than fixing it) lets the object settle so that loads redistribute —
   the "L∞" grasp wrench space of force-bounded contacts.
5. **Task success** (:func:`~softact.study.hold.evaluate_grasp`): over the load frames up to the end of the hold
   phase (the object carried by the hand, or the bulb twisted in its socket), the grasp holds on
   at least ``hold_fraction`` of them, and the object's pose at the end of the hold phase is
   within ``position_tolerance`` and ``angle_tolerance_deg`` of the demonstration's. The object
   pose is not simulated: it follows the demonstration while held and is **dropped** at the first
   run of more than ``max_slip_frames`` consecutive failing load frames — a carried object then
   falls back to the table (height = its resting height), a twisted bulb stays at the angle it
   had reached — so the pose test fails when a slip interrupts the lift, twist or reorientation.

Required wrench on the object from the hand (``task_scene``): carried frames (the demo's
``object_supported`` = 0): ``F = m (a − g)``, ``τ = I_w α + ω × I_w ω`` about the centre of mass,
from finite differences of the demo's object pose (all six components must balance). Twist frames
(phase ``twist``, object in the socket): only the torque about the bulb axis must balance,
``axisᵀτ = twist_torque · sign(twist_angle) + axisᵀ(I_w α + ω × I_w ω)``; the socket takes the
rest. Other supported frames carry no requirement.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from collections.abc import Callable
from typing import Any, Literal

import numpy as np
from scipy.spatial.transform import Rotation

from softact.config import require
from softact.demo import Demo
from softact.errors import InputError
from softact.geometry import quat_to_matrix
from softact.hands.spine import QuasiStaticSpineHand
from softact.study.bodies import BodyContacts, body_contacts
from softact.synth.contacts import GRAVITY
from softact.synth.objects import RigidObject
from softact.synth.tasks import TASKS, task_spec

log = logging.getLogger(__name__)

LOAD_NONE, LOAD_CARRIED, LOAD_AXIAL_TORQUE = 0, 1, 2
"""Load kinds of a frame: no requirement, full 6-D wrench (carried), torque about the object axis only."""


@dataclass(kw_only=True, frozen=True)
class ContactConfig:
    """Parameters of the quasi-static contact model and of the success test."""

    friction: float = 0.6
    """Coulomb friction coefficient μ between pad and object (the FEM scene's value)."""
    tip_radius: float = 0.008
    """Radius of the spherical fingertip pad, m (0 = a point fingertip); at most the hand's ``tip_offset``."""
    pad_stiffness: float = 500.0
    """Linear contact stiffness of the soft pad in series with the finger, N/m (≈ 2 E* a for the
    FEM elastomer, E* = E/(1−ν²) ≈ 165 kPa, at a contact radius a ≈ 1.5 mm)."""
    pyramid_edges: int = 8
    """Edges of the friction pyramid inscribed in the Coulomb cone."""
    margin_cap: float = 10.0
    """Upper bound of the LP's wrench scale s (reported margin saturates here)."""
    hold_fraction: float = 0.9
    """Fraction of load frames on which the grasp must hold (s ≥ 1)."""
    max_slip_frames: int = 3
    """Longest run of consecutive failing load frames that does not drop the object (3 = 50 ms at 60 fps)."""
    position_tolerance: float = 0.01
    """Largest object position error at the end of the hold phase, m."""
    angle_tolerance_deg: float = 10.0
    """Largest object orientation error at the end of the hold phase, degrees."""
    include_inertia: bool = True
    """Add the object's inertial wrench (m a, I α + ω × I ω) to gravity and the socket torque."""
    closure_stride: int = 4
    """Diagnostic ``geometric_hold_fraction`` is computed on every this-many-th load frame."""
    closure_force: float = 1000.0
    """Normal-force bound of every touching pad in the geometric diagnostic, N (≈ unbounded)."""
    path_samples: int = 9
    """Points on the segment from the previous resting pad centre to the free-space centre at which
    the first touch is searched (then refined by bisection)."""
    path_bisections: int = 8
    """Bisection steps refining the first touch along that segment."""
    pad_friction: Literal["frictionless", "coulomb"] = "frictionless"
    """Friction of the pad's contact equilibrium. ``frictionless``: the object pushes the pad along
    its normal only, so a pad pressed obliquely slides along the surface. ``coulomb``: stick/slip —
    a pad sticks at the point where it touched while its tangential force stays inside the friction
    cone ``‖f_t‖ ≤ μ f_n`` and slides (kinetic, ``‖f_t‖ = μ f_n``) otherwise (:func:`coulomb_pad`).
    The hold test (the wrench LP) is the same in both modes."""
    stick_iterations: int = 8
    """Newton steps of the sticking pad's equilibrium (and of the sliding one's normal force)."""
    finger_bodies: bool = False
    """Also let the fingers' capsule bodies touch the object (:mod:`softact.study.bodies`); their
    contacts join the pads' in the hold test."""
    body_radius: float = 0.008
    """Radius of the finger-body capsules, m (the FEM finger's radius)."""
    body_samples: int = 9
    """Samples per capsule of the closest-point search (then refined)."""

    def __post_init__(self) -> None:
        require(self.friction >= 0, "friction", f"must be >= 0, got {self.friction}")
        require(self.tip_radius >= 0, "tip_radius", f"must be >= 0 m, got {self.tip_radius}")
        require(self.pad_stiffness > 0, "pad_stiffness", f"must be > 0 N/m, got {self.pad_stiffness}")
        require(self.pyramid_edges >= 3, "pyramid_edges", f"must be >= 3, got {self.pyramid_edges}")
        require(self.margin_cap >= 1, "margin_cap", f"must be >= 1, got {self.margin_cap}")
        require(0 < self.hold_fraction <= 1, "hold_fraction", f"must be in (0, 1], got {self.hold_fraction}")
        require(self.max_slip_frames >= 0, "max_slip_frames", f"must be >= 0, got {self.max_slip_frames}")
        require(self.position_tolerance > 0, "position_tolerance", f"must be > 0 m, got {self.position_tolerance}")
        require(0 < self.angle_tolerance_deg < 180, "angle_tolerance_deg", f"must be in (0, 180), got {self.angle_tolerance_deg}")
        require(self.closure_stride >= 1, "closure_stride", f"must be >= 1, got {self.closure_stride}")
        require(self.closure_force > 0, "closure_force", f"must be > 0 N, got {self.closure_force}")
        require(self.path_samples >= 2, "path_samples", f"must be >= 2, got {self.path_samples}")
        require(self.path_bisections >= 0, "path_bisections", f"must be >= 0, got {self.path_bisections}")
        require(self.pad_friction in ("frictionless", "coulomb"), "pad_friction",
                f"must be 'frictionless' or 'coulomb', got {self.pad_friction!r}")
        require(self.stick_iterations >= 1, "stick_iterations", f"must be >= 1, got {self.stick_iterations}")
        require(self.body_radius > 0, "body_radius", f"must be > 0 m, got {self.body_radius}")
        require(self.body_samples >= 3, "body_samples", f"must be >= 3, got {self.body_samples}")


@dataclass(kw_only=True, eq=False)
class TaskScene:
    """The object of a task and what the hand must do with it, per frame (world frame)."""

    task: str
    """Task name (one of :data:`softact.synth.tasks.TASKS`)."""
    obj: RigidObject
    """Object primitive (its frame's origin is the centre of mass)."""
    fps: float
    """Frame rate, 1/s."""
    object_pose: np.ndarray
    """``(T, 7)`` demonstrated object pose: position (m) + quaternion (w, x, y, z)."""
    load: np.ndarray
    """``(T,)`` int: :data:`LOAD_NONE`, :data:`LOAD_CARRIED` or :data:`LOAD_AXIAL_TORQUE`."""
    wrench: np.ndarray
    """``(T, 6)`` required force (N) and torque about the centre of mass (N·m) from the hand."""
    axis: np.ndarray
    """``(T, 3)`` object symmetry axis in the world (the twist axis), unit."""
    end_frame: int
    """Last frame of the hold phase: where the evaluation window ends and the pose is checked."""

    @property
    def num_frames(self) -> int:
        """Frames ``T``."""
        return int(self.object_pose.shape[0])

    @property
    def rotation(self) -> np.ndarray:
        """``(T, 3, 3)`` object orientation."""
        return quat_to_matrix(self.object_pose[:, 3:])

    def frame(self, t: int) -> "TaskScene":
        """The one-frame scene of frame ``t`` (its load kept; ``end_frame`` 0)."""
        sl = slice(t, t + 1)
        return TaskScene(task=self.task, obj=self.obj, fps=self.fps, object_pose=self.object_pose[sl], load=self.load[sl],
                         wrench=self.wrench[sl], axis=self.axis[sl], end_frame=0)

    def load_frames(self) -> np.ndarray:
        """Indices of the frames with a requirement, up to :attr:`end_frame`."""
        return np.flatnonzero((self.load != LOAD_NONE) & (np.arange(self.num_frames) <= self.end_frame))

    def rows(self, t: int) -> np.ndarray:
        """Selection ``(r, 6)`` of the wrench components that must balance at frame ``t``."""
        if self.load[t] == LOAD_CARRIED:
            return np.eye(6)
        if self.load[t] == LOAD_AXIAL_TORQUE:
            return np.concatenate([np.zeros(3), self.axis[t]])[None]
        return np.zeros((0, 6))


def _phase_names(demo: Demo) -> tuple[np.ndarray, list[str]]:
    if "phase" not in demo.extras or "phase_names" not in demo.extras:
        raise InputError(f"demo of task {demo.task!r}: keys 'phase' and 'phase_names' are needed for the success test "
                         "(demos made by softact make-demo have them)")
    phase = np.asarray(demo.extras["phase"]).astype(np.int64)
    names = str(demo.extras["phase_names"]).split(",")
    if phase.shape != (demo.num_frames,) or phase.min() < 0 or phase.max() >= len(names):
        raise InputError(f"demo of task {demo.task!r}: key 'phase': expected ints in [0, {len(names)}) of shape [{demo.num_frames}]")
    return phase, names


def angular_velocity(rot: np.ndarray, fps: float) -> np.ndarray:
    """World angular velocity ``(T, 3)`` (rad/s) of a rotation sequence ``(T, 3, 3)`` by central differences."""
    t = rot.shape[0]
    if t < 2:
        return np.zeros((t, 3))
    nxt = np.concatenate([rot[1:], rot[-1:]])
    prv = np.concatenate([rot[:1], rot[:-1]])
    span = np.full(t, 2.0)
    span[0] = span[-1] = 1.0
    rv = Rotation.from_matrix(nxt @ np.swapaxes(prv, 1, 2)).as_rotvec()
    return rv * fps / span[:, None]


def task_scene(demo: Demo, *, include_inertia: bool = True) -> TaskScene:
    """Object, load frames and required wrench of a ``softact make-demo`` demonstration.

    Raises:
        InputError: A demo without a known task, object pose or phase labels.
    """
    if demo.task not in TASKS:
        raise InputError(f"demo task {demo.task!r}: the success test knows the objects of {list(TASKS)} only")
    if demo.object_pose is None:
        raise InputError(f"demo of task {demo.task!r}: key 'object_pose' is needed for the success test")
    spec = task_spec(demo.task)
    obj = spec.obj
    phase, names = _phase_names(demo)
    supported = np.asarray(demo.extras.get("object_supported", np.zeros(demo.num_frames))).astype(bool)
    if supported.shape != (demo.num_frames,):
        raise InputError(f"demo of task {demo.task!r}: key 'object_supported': expected shape [{demo.num_frames}]")
    dt = 1.0 / demo.fps
    pose = np.asarray(demo.object_pose, dtype=np.float64)
    pos = pose[:, :3]
    rot = quat_to_matrix(pose[:, 3:])
    acc = np.gradient(np.gradient(pos, dt, axis=0), dt, axis=0) if demo.num_frames >= 3 else np.zeros_like(pos)
    omega = angular_velocity(rot, demo.fps)
    alpha = np.gradient(omega, dt, axis=0) if demo.num_frames >= 3 else np.zeros_like(omega)
    if not include_inertia:
        acc, omega, alpha = np.zeros_like(acc), np.zeros_like(omega), np.zeros_like(alpha)
    i_w = rot @ obj.inertia @ np.swapaxes(rot, 1, 2)
    iw_omega = np.einsum("tij,tj->ti", i_w, omega)
    torque = np.einsum("tij,tj->ti", i_w, alpha) + np.cross(omega, iw_omega)
    force = obj.mass * (acc - GRAVITY)
    axis = rot[:, :, 2]
    twist = np.zeros(demo.num_frames, dtype=bool)
    if "twist" in names:
        twist = phase == names.index("twist")
    torque = torque + np.where(twist[:, None], spec.twist_torque * np.sign(spec.twist_angle) * axis, 0.0)
    load = np.where(~supported, LOAD_CARRIED, np.where(twist, LOAD_AXIAL_TORQUE, LOAD_NONE)).astype(np.int64)
    hold = np.flatnonzero(phase == names.index("hold")) if "hold" in names else np.zeros(0, dtype=np.int64)
    end = int(hold[-1]) if hold.size else demo.num_frames - 1
    return TaskScene(task=demo.task, obj=obj, fps=float(demo.fps), object_pose=pose, load=load,
                     wrench=np.concatenate([force, torque], axis=1), axis=axis, end_frame=end)


@dataclass(kw_only=True, eq=False)
class FingertipContacts:
    """Pad contacts of every robot finger per frame (world frame). Shapes ``(T, N_f, ...)``."""

    centre: np.ndarray
    """``(T, N_f, 3)`` commanded pad centre, m."""
    signed_distance: np.ndarray
    """``(T, N_f)`` object signed distance of the pad centre, m."""
    active: np.ndarray
    """``(T, N_f)`` bool: the pad touches the object."""
    point: np.ndarray
    """``(T, N_f, 3)`` contact point on the object surface, m."""
    normal: np.ndarray
    """``(T, N_f, 3)`` outward object normal at the contact."""
    depth: np.ndarray
    """``(T, N_f)`` penetration of the commanded pad, m (0 without contact)."""
    compliance: np.ndarray
    """``(T, N_f)`` normal compliance nᵀ C n + 1/k_pad, m/N."""
    force: np.ndarray
    """``(T, N_f)`` normal force magnitude N_i, N (0 without contact)."""
    resolved_centre: np.ndarray
    """``(T, N_f, 3)`` pad centre where the finger rests under the contact force, EE frame, m: the
    free-space centre of the actuation ``τ + J_θᵀ (N n)`` (the object's push on the finger added to
    the commanded torques). This is where the pad actually is; tracking is measured there."""
    resolved_local: np.ndarray
    """``(N_f, 3)`` resting pad centre of the last frame in the object frame, m (where the next frame's
    contact search starts)."""
    tangential: np.ndarray | None = None
    """``(T, N_f, 3)`` tangential (friction) force of the object on each finger, world frame, N
    (``pad_friction = coulomb``; None when frictionless)."""
    sticking: np.ndarray | None = None
    """``(T, N_f)`` bool: the pad sticks (inside the friction cone); False where it slides or is free."""
    anchor_local: np.ndarray | None = None
    """``(N_f, 3)`` stick point of the last frame (the pad centre's rest position of the tangential
    spring), object frame, m; NaN where the pad is free. A plant passes it on as ``previous_anchor``."""
    bodies: BodyContacts | None = None
    """Finger-body contacts (``finger_bodies``), or None."""

    @property
    def force_on_finger(self) -> np.ndarray:
        """``(T, N_f, 3)`` contact force the object applies to each finger (normal + friction), N."""
        f = self.force[..., None] * self.normal
        return f if self.tangential is None else f + self.tangential


def pad_hand(hand: QuasiStaticSpineHand, tip_radius: float) -> QuasiStaticSpineHand:
    """The spine hand whose "fingertip" is the pad centre (``tip_radius`` behind the tip point).

    Raises:
        InputError: A hand that is not a spine hand, or a pad radius beyond its tip offset.
    """
    cfg = getattr(hand, "config", None)
    if not isinstance(hand, QuasiStaticSpineHand) or cfg is None:
        raise InputError(f"hand: the contact model needs a QuasiStaticSpineHand, got {type(hand).__name__}")
    if tip_radius > cfg.tip_offset + 1e-12:
        raise InputError(f"tip_radius: {tip_radius} m exceeds the hand's tip_offset {cfg.tip_offset} m "
                         "(the pad centre must lie on the last capsule)")
    return QuasiStaticSpineHand(dataclasses.replace(cfg, tip_offset=max(cfg.tip_offset - tip_radius, 0.0)))


def _first_hit(obj: RigidObject, start: np.ndarray, stop: np.ndarray, radius: float, samples: int,
               bisections: int) -> tuple[np.ndarray, np.ndarray]:
    """First point of each segment ``start → stop`` (object frame, ``(N, 3)``) where ``sdf < radius``.

    Returns:
        ``(point (N, 3), hit (N,) bool)``; the point is ``stop`` where the segment never enters.
    """
    s = np.linspace(0.0, 1.0, samples)
    pts = start[:, None] + s[None, :, None] * (stop - start)[:, None]  # (N, S, 3)
    inside = obj.sdf(pts.reshape(-1, 3)).reshape(len(start), samples) < radius
    hit = inside.any(axis=1)
    k = np.argmax(inside, axis=1)
    lo = np.where(k > 0, s[np.maximum(k - 1, 0)], 0.0)
    hi = s[k]
    for _ in range(bisections if samples > 1 else 0):
        mid = 0.5 * (lo + hi)
        m_in = obj.sdf(start + mid[:, None] * (stop - start)) < radius
        hi, lo = np.where(m_in, mid, hi), np.where(m_in, lo, mid)
    hi = np.where(k > 0, hi, 0.0)
    point = np.where(hit[:, None], start + hi[:, None] * (stop - start), stop)
    return point, hit


def _blocked_equilibrium(centre_hand: QuasiStaticSpineHand, act: np.ndarray, j_theta: np.ndarray, n_ee: np.ndarray,
                         depth: np.ndarray, cfg: ContactConfig, free: np.ndarray, *, plane: np.ndarray,
                         iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """Normal force and resting pad centre of fingers pressed onto a contact plane (one frame, EE frame).

    Finger ``f`` touches the plane through ``plane[f]`` (the point where the pad centre would just
    touch, m) with unit normal ``n_ee[f]``. The object's push ``N n`` adds ``J_θᵀ N n`` to the
    commanded torques; ``N`` solves ``nᵀ(c(τ + J_θᵀ N n) − plane) + N / k_pad = 0`` by bisection on
    ``[0, d k_pad]`` (the nonlinear finger, not its linearisation, so large deflections stay valid).

    Returns:
        ``(force (N_f,) N, resting centre (N_f, 3) m)``; fingers with ``depth ≤ 0`` keep ``free``.
    """
    on = depth > 0

    def gap(n_force: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau = act + np.einsum("fia,fi->fa", j_theta, n_force[:, None] * n_ee)
        c = centre_hand.fingertip_positions(tau)
        return np.einsum("fi,fi->f", n_ee, c - plane) + n_force / cfg.pad_stiffness, c

    # Bracket the smallest root (the first equilibrium met while loading; a soft finger bent far
    # enough curls over and the gap is no longer monotone): grow from the linear estimate.
    linear = np.where(on, depth / np.maximum(np.einsum("fi,fia,fja,fj->f", n_ee, j_theta, j_theta, n_ee)
                                             / centre_hand.config.joint_stiffness + 1.0 / cfg.pad_stiffness, 1e-12), 0.0)
    lo = np.zeros_like(depth)
    hi = np.where(on, depth * cfg.pad_stiffness, 0.0)
    found = ~on
    for factor in (0.25, 0.5, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0):
        trial = np.minimum(factor * linear, depth * cfg.pad_stiffness)
        g, _ = gap(trial)
        newly = ~found & (g >= 0)
        hi = np.where(newly, trial, hi)
        found |= newly
        lo = np.where(~found, trial, lo)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        g, _ = gap(mid)
        lo, hi = np.where(g < 0, mid, lo), np.where(g < 0, hi, mid)
    n_force = np.where(on, 0.5 * (lo + hi), 0.0)
    _, c = gap(n_force)
    return n_force, np.where(on[:, None], c, free)


def coulomb_pad(tip_of: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]], anchor: np.ndarray, normal: np.ndarray, *,
                friction: float, pad_stiffness: float, iterations: int = 8) -> dict[str, np.ndarray]:
    """Coulomb stick/slip equilibrium of pads held at stick points (one frame; any one frame of reference).

    Pad ``i`` is an isotropic spring of stiffness ``k_pad`` between its centre ``c_i`` and its stick
    point (anchor) ``a_i``, which lies on the plane through the touching position with the object's
    outward normal ``n_i``. ``tip_of(f)`` gives the centre where the fingers come to rest under the
    object's forces ``f (N, 3)`` on them and its derivative ``∂c/∂f (N, 3, 3)`` (m/N).

    1. **Stick trial**: ``c(f) + f / k_pad = a`` by Newton steps from ``f = 0``. Normal force
       ``f_n = nᵀ f``; tangential force ``f_t = f − f_n n``.
    2. ``f_n ≤ 0``: the finger pulls away — **released** (``f = 0``, free centre).
    3. ``‖f_t‖ ≤ μ f_n``: **sticks** at ``a``.
    4. Otherwise it **slides** (kinetic friction): ``f = N (n + μ t̂)`` with ``t̂ = f_t / ‖f_t‖`` of the
       trial (the return map onto the cone), ``N`` from ``nᵀ(c(f) − a) + N / k_pad = 0`` (Newton);
       the stick point moves to ``c + f / k_pad`` (on the same plane, the spring stretched to the cone).

    Args:
        tip_of: ``f (N, 3) → (c (N, 3), ∂c/∂f (N, 3, 3))``.
        anchor: ``(N, 3)`` stick points, m.
        normal: ``(N, 3)`` outward unit object normals.
        friction: μ.
        pad_stiffness: ``k_pad``, N/m.
        iterations: Newton steps of each solve.

    Returns:
        ``force (N, 3)`` on the finger (N), ``normal_force (N,)``, ``centre (N, 3)`` resting centre,
        ``anchor (N, 3)`` updated stick point, ``stick (N,)`` and ``on (N,)`` (in contact) bools.
    """
    a = np.asarray(anchor, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    eye = np.eye(3) / pad_stiffness
    f = np.zeros_like(a)
    c, dc = tip_of(f)
    res = a - c
    for _ in range(iterations):
        step = np.linalg.solve(dc + eye, res[..., None])[..., 0]
        # Backtracking: accept a (halved) Newton step only where it lowers the residual (a far-bent finger is nonlinear).
        lam = np.ones(len(a))
        for _ in range(6):
            trial = f + lam[:, None] * step
            c_t, dc_t = tip_of(trial)
            res_t = a - c_t - trial / pad_stiffness
            ok = np.isfinite(res_t).all(axis=1) & (np.linalg.norm(res_t, axis=1) <= np.linalg.norm(res, axis=1))
            if ok.all():
                break
            lam = np.where(ok, lam, 0.5 * lam)
        ok = np.isfinite(res_t).all(axis=1) & (np.linalg.norm(res_t, axis=1) <= np.linalg.norm(res, axis=1))
        f = np.where(ok[:, None], trial, f)
        res = np.where(ok[:, None], res_t, res)
        dc = np.where(ok[:, None, None], dc_t, dc)
    fn = np.einsum("fi,fi->f", n, f)
    ft = f - fn[:, None] * n
    ft_norm = np.linalg.norm(ft, axis=1)
    on = fn > 0
    stick = on & (ft_norm <= friction * fn * (1 + 1e-9) + 1e-12)
    slide = on & ~stick
    force = np.where(stick[:, None], f, 0.0)
    new_anchor = a.copy()
    if slide.any():
        t_hat = np.where(slide[:, None], ft / np.maximum(ft_norm, 1e-15)[:, None], 0.0)
        d = n + friction * t_hat

        def gap(big: np.ndarray) -> np.ndarray:
            c, _ = tip_of(big[:, None] * d)
            return np.einsum("fi,fi->f", n, c - a) + big / pad_stiffness

        # Normal force of the sliding pad: bracket the first root of the gap from f_n of the trial, then bisect.
        lo = np.zeros(len(a))
        hi = np.where(slide, np.maximum(fn, 1e-9), 0.0)
        found = ~slide
        for _ in range(12):
            g = gap(hi)
            newly = ~found & (g >= 0)
            found |= newly
            lo = np.where(found, lo, hi)
            hi = np.where(found, hi, 2.0 * hi)
        for _ in range(4 * iterations):
            mid = 0.5 * (lo + hi)
            g = gap(mid)
            lo, hi = np.where(g < 0, mid, lo), np.where(g < 0, hi, mid)
        big = np.where(slide & found, 0.5 * (lo + hi), 0.0)
        on = on & ~(slide & (big <= 0))
        slide = slide & on
        force = np.where(slide[:, None], big[:, None] * d, force)
    centre, _ = tip_of(force)
    if slide.any():
        new_anchor = np.where(slide[:, None], centre + force / pad_stiffness, a)
    bad = ~(np.isfinite(force).all(axis=1) & np.isfinite(centre).all(axis=1) & np.isfinite(new_anchor).all(axis=1))
    if bad.any():  # a solve that did not converge: release the pad rather than report a force that is not there
        on, stick = on & ~bad, stick & ~bad
        force = np.where(bad[:, None], 0.0, force)
        centre, _ = tip_of(force)
        new_anchor = np.where(bad[:, None], a, new_anchor)
    return {"force": force, "normal_force": np.einsum("fi,fi->f", n, force), "centre": centre, "anchor": new_anchor,
            "stick": stick, "on": on}


def fingertip_contacts(hand: QuasiStaticSpineHand, actuation: np.ndarray, ee_pose: np.ndarray, scene: TaskScene,
                       cfg: ContactConfig, *, previous: np.ndarray | None = None,
                       previous_anchor: np.ndarray | None = None) -> FingertipContacts:
    """Evaluate the pad contact model (module docstring, steps 1–3) along a trajectory.

    The pad cannot pass through the object. Normally (step 2) the contact is the face nearest the
    free-space centre ``c``: ``q = c``, ``n = ∇sdf(c)``, ``d = r − sdf(c)``. When that normal has
    flipped against the previous frame's contact normal (or, out of contact, points along the
    motion) the centre has gone through the object, as a force feed-forward can drive it through a
    small one; the contact is then the first touch on the path from where the pad rested at
    ``t − 1`` (object frame; ``previous``, or the free-space centre at ``t = 0``) to ``c``: the first
    point ``q`` of that segment with ``sdf < r``, its normal ``n``, and the depth of ``c`` below the
    tangent plane there, ``d = r − sdf(q) − nᵀ(c − q)``. The normal force and the resting centre
    solve the nonlinear equilibrium against the tangent plane (``_blocked_equilibrium``); for small
    depths ``N`` equals the linear ``d / (nᵀ C n + 1/k_pad)`` of step 3.

    With ``cfg.pad_friction = "coulomb"`` a pad that touches keeps a stick point (object frame, so it
    moves with the object): where its centre first touched (the point ``q`` above, lifted to the
    touching position). While it stays in contact its equilibrium is :func:`coulomb_pad` about that
    point — the object's force on the finger ``f`` adds ``J_θᵀ f`` to the commanded torques — so it
    sticks inside the friction cone and slides along the surface (its stick point moving, projected
    back onto the surface offset by the pad radius) outside it; it is released when the normal force
    would pull (``f_n ≤ 0``), and a released pad whose free-space centre still penetrates touches anew.

    Args:
        hand: The spine hand that executes the actuation.
        actuation: ``(T, N_f, A)`` commands, N·m (clipped to the hand's limits).
        ee_pose: ``(T, 7)`` EE pose in the world.
        scene: The task's object and its pose.
        cfg: Contact parameters.
        previous: ``(N_f, 3)`` resting pad centre before frame 0, object frame, m (a plant stepping
            one frame at a time passes the previous frame's ``resolved_local``).
        previous_anchor: ``(N_f, 3)`` stick points before frame 0 (object frame, NaN = free), for
            ``pad_friction = coulomb`` (the previous frame's ``anchor_local``).

    Raises:
        InputError: Mismatched frame counts or hand layout.
    """
    act = np.asarray(actuation, dtype=np.float64)
    t_n = scene.num_frames
    if act.shape[0] != t_n or ee_pose.shape != (t_n, 7):
        raise InputError(f"contact model: actuation {act.shape} / ee_pose {ee_pose.shape} do not match the task's {t_n} frames")
    lo, hi = hand.actuation_limits()
    act = np.clip(act, lo, hi)
    centre_hand = pad_hand(hand, cfg.tip_radius)
    c_ee, jac = centre_hand.fingertip_positions_and_jacobian(act)  # (T, N_f, 3), (T, N_f, 3, A)
    r_ee = quat_to_matrix(ee_pose[:, 3:])
    centre = np.einsum("tij,tfj->tfi", r_ee, c_ee) + ee_pose[:, None, :3]
    r_obj = scene.rotation
    p_obj = scene.object_pose[:, :3]
    local = np.einsum("tji,tfj->tfi", r_obj, centre - p_obj[:, None])
    nf = act.shape[1]
    obj = scene.obj
    sdf = obj.sdf(local.reshape(-1, 3)).reshape(t_n, nf)
    k = hand.config.joint_stiffness
    j_theta = k * jac  # ∂c/∂θ, m/rad
    comp = j_theta @ np.swapaxes(j_theta, -1, -2) / k  # J_θ K⁻¹ J_θᵀ, (T, N_f, 3, 3), m/N
    r_loc = np.einsum("tji,tjk->tik", r_obj, r_ee)  # EE → object frame
    n_loc = np.zeros((t_n, nf, 3))
    q_loc = local.copy()
    depth = np.zeros((t_n, nf))
    cn = np.zeros((t_n, nf))
    force = np.zeros((t_n, nf))
    resolved = c_ee.copy()
    rest = local[0].copy() if previous is None else np.asarray(previous, dtype=np.float64).reshape(nf, 3)
    coulomb = cfg.pad_friction == "coulomb"
    anchor = np.full((nf, 3), np.nan) if previous_anchor is None else np.asarray(previous_anchor, dtype=np.float64).reshape(nf, 3).copy()
    tangential = np.zeros((t_n, nf, 3)) if coulomb else None
    sticking = np.zeros((t_n, nf), dtype=bool) if coulomb else None
    for t in range(t_n):
        # Pressed into the face nearest the free-space centre, unless that face's normal has flipped
        # against the previous contact's (or against the motion): the centre went through the object.
        n_free = obj.normal(local[t])
        prev_in = obj.sdf(rest) < cfg.tip_radius
        flip = np.where(prev_in, np.einsum("fi,fi->f", n_free, obj.normal(rest)) < 0,
                        np.einsum("fi,fi->f", n_free, local[t] - rest) > 0)
        flip |= np.linalg.norm(n_free, axis=1) < 0.5  # on the medial axis (e.g. a sphere's centre): no normal
        use_free = (sdf[t] < cfg.tip_radius) & ~flip
        q_path, hit_path = _first_hit(obj, rest, local[t], cfg.tip_radius, cfg.path_samples, cfg.path_bisections)
        q = np.where(use_free[:, None], local[t], q_path)
        hit = use_free | hit_path
        n_q = np.where(use_free[:, None], n_free, obj.normal(q))
        s_q = obj.sdf(q)
        d = np.where(hit, cfg.tip_radius - s_q - np.einsum("fi,fi->f", n_q, local[t] - q), 0.0)
        d = np.maximum(d, 0.0)
        n_ee = np.einsum("ji,fj->fi", r_loc[t], n_q)  # object → EE frame
        cn[t] = np.einsum("fi,fij,fj->f", n_ee, comp[t], n_ee) + 1.0 / cfg.pad_stiffness
        depth[t], n_loc[t], q_loc[t] = d, n_q, q
        # Where the pad centre just touches the tangent plane at q (object frame).
        touch_loc = q + (cfg.tip_radius - s_q)[:, None] * n_q
        if coulomb:
            # A new contact sticks where the pad first met the surface on its way from its last rest.
            path_touch = q_path + (cfg.tip_radius - obj.sdf(q_path))[:, None] * obj.normal(q_path)
            first_touch = np.where(hit_path[:, None], path_touch, touch_loc)
            anchor = _coulomb_frame(centre_hand, obj, act[t], j_theta[t], c_ee[t], r_loc[t], ee_pose[t, :3], r_ee[t],
                                    p_obj[t], r_obj[t], anchor, first_touch, d, cfg, t, depth, n_loc, q_loc, force, resolved,
                                    tangential, sticking)
        elif np.any(d > 0):
            touch_ee = np.einsum("ij,fj->fi", r_ee[t].T, np.einsum("ij,fj->fi", r_obj[t], touch_loc) + p_obj[t] - ee_pose[t, :3])
            force[t], resolved[t] = _blocked_equilibrium(centre_hand, act[t], j_theta[t], n_ee, d, cfg, c_ee[t], plane=touch_ee)
        rest = np.einsum("ij,fj->fi", r_loc[t], resolved[t]) + np.einsum("ji,j->i", r_obj[t], ee_pose[t, :3] - p_obj[t])
    active = depth > 0
    normal = np.einsum("tij,tfj->tfi", r_obj, n_loc)
    # Surface point nearest the first-touch point q (on the object where the pad meets it).
    s_q_all = obj.sdf(q_loc.reshape(-1, 3)).reshape(t_n, nf)
    point = np.einsum("tij,tfj->tfi", r_obj, q_loc - s_q_all[..., None] * n_loc) + p_obj[:, None]
    point = np.where(active[..., None], point, centre)
    if tangential is not None:
        tangential = np.einsum("tij,tfj->tfi", r_ee, tangential)  # EE → world
    bodies = None
    if cfg.finger_bodies:
        bodies = body_contacts(hand, act, ee_pose, obj, scene.object_pose, body_radius=cfg.body_radius,
                               pad_stiffness=cfg.pad_stiffness, samples=cfg.body_samples)
    return FingertipContacts(centre=centre, signed_distance=sdf, active=active, point=point, normal=normal,
                             depth=depth, compliance=cn, force=force, resolved_centre=resolved,
                             resolved_local=rest, tangential=tangential, sticking=sticking,
                             anchor_local=anchor if coulomb else None, bodies=bodies)


def _coulomb_frame(centre_hand: QuasiStaticSpineHand, obj: RigidObject, act: np.ndarray, j_theta: np.ndarray, free: np.ndarray,
                   r_loc: np.ndarray, ee_pos: np.ndarray, r_ee: np.ndarray, p_obj: np.ndarray, r_obj: np.ndarray,
                   anchor: np.ndarray, touch_loc: np.ndarray, d: np.ndarray, cfg: ContactConfig, t: int, depth: np.ndarray,
                   n_loc: np.ndarray, q_loc: np.ndarray, force: np.ndarray, resolved: np.ndarray, tangential: np.ndarray,
                   sticking: np.ndarray) -> np.ndarray:
    """One frame of the Coulomb pad model (fingertip_contacts); fills row ``t`` of the outputs, returns the new stick points."""

    def tip_of(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        tau = act + np.einsum("fia,fi->fa", j_theta, f)
        c, jac = centre_hand.fingertip_positions_and_jacobian(tau)
        return c, np.einsum("fia,fja->fij", jac, j_theta)

    def to_ee(p_loc: np.ndarray) -> np.ndarray:
        return np.einsum("ij,fj->fi", r_ee.T, np.einsum("ij,fj->fi", r_obj, p_loc) + p_obj - ee_pos)

    held = ~np.isnan(anchor[:, 0])
    fresh = ~held & (d > 0)
    anchor = np.where(fresh[:, None], touch_loc, anchor)
    has = held | fresh
    if not has.any():
        return anchor
    sol = None
    for attempt in range(2):
        safe = np.where(has[:, None], anchor, touch_loc)
        n_a = obj.normal(safe)
        n_ee = np.einsum("ji,fj->fi", r_loc, n_a)
        sol = coulomb_pad(tip_of, np.where(has[:, None], to_ee(safe), free), n_ee, friction=cfg.friction,
                          pad_stiffness=cfg.pad_stiffness, iterations=cfg.stick_iterations)
        again = held & has & ~sol["on"] & (d > 0)  # released, but its free-space centre still presses in: touch anew
        if attempt == 1 or not again.any():
            break
        anchor = np.where(again[:, None], touch_loc, anchor)
        held = held & ~again
    on = has & sol["on"]
    # New stick points (object frame), lifted back onto the surface offset by the pad radius.
    a_loc = np.einsum("ij,fj->fi", r_loc, sol["anchor"]) + np.einsum("ji,j->i", r_obj, ee_pos - p_obj)
    a_loc = a_loc - (obj.sdf(a_loc) - cfg.tip_radius)[:, None] * obj.normal(a_loc)
    n_on = obj.normal(np.where(on[:, None], a_loc, touch_loc))
    fn = np.where(on, sol["normal_force"], 0.0)
    force[t] = fn
    resolved[t] = np.where(on[:, None], sol["centre"], free)
    tangential[t] = np.where(on[:, None], sol["force"] - fn[:, None] * n_ee, 0.0)
    sticking[t] = on & sol["stick"]
    pen = np.einsum("fi,fi->f", n_ee, np.where(on[:, None], to_ee(np.where(on[:, None], a_loc, touch_loc)), free) - free)
    depth[t] = np.where(on, np.maximum(pen, 1e-9), 0.0)
    n_loc[t] = np.where(on[:, None], n_on, n_loc[t])
    q_loc[t] = np.where(on[:, None], a_loc, q_loc[t])
    return np.where(on[:, None], a_loc, np.nan)
