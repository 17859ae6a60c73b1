"""A scripted reference finger controller for the writing task (resolved-rate, from observations).

Per policy step the controller asks the pen tip to move by

    d = k_p · (x_tg − x̂_ext) + k_ff · v_tg · Δt      (clipped to ``max_step``)

with ``x_tg − x̂_ext`` and ``v_tg`` read from the observation (the estimator's tip for the full
method, the wrist axis for the variants without extrinsic perception), and turns it into pad
motions along each finger's radial direction ``u_i`` and the vertical:

* **tilt** (``tilt_gain``, the default mechanism): pad ``i`` moves vertically by
  ``g_z · d·u_i``. Lifting the pads on the side the tip should go to and lowering the others
  rotates the pen about its grasp point, swinging the tip by ``L/r`` (≈ 18: tip 40 mm below the
  pads, pen radius 2.25 mm) times the pad motion; ``g_z = r/L ≈ 0.056`` is the rigid no-slip
  ratio. The three vertical motions sum to zero (``Σ u_i = 0``), so the pen's height is kept.
* **translation** (``translation_gain``): pad ``i`` moves radially by ``g_t · d·u_i``, which
  translates the grasp. The fingers flex only in their own radial–vertical plane, so the
  tangential parts must slip at the pads; on this simulator (pad friction 0.5–1.0) the pen jams
  between the two pads that would have to slip, pivots about its tip and the retreating pad loses
  it (measured in ``docs/writing.md``), so this is off by default.

Each finger's joint step solves the damped least squares of its contact point's 2×2 radial–
vertical Jacobian (:func:`contact_jacobian`, from the hand kinematics of :mod:`hand`). The action
is ``Δq / (v_max · Δt)``, scaled down uniformly when a component exceeds 1 so the direction is
kept. Only observable quantities enter: the joint angles (``x_fg``), the target relative to the
estimated tip, the target velocity, the pad force magnitudes and the tip-force estimate (grip
term, off by default), and the estimated tip relative to the wrist (tip-offset bound).

Two bounds, off by default and set for the Newton backend (``configs/writing_newton_bc.yaml``),
keep the stick–slip of the tip on the paper from running away: ``max_pad_offset`` bounds how far
the fingers have tilted the pads (read from the joint angles), which otherwise winds up while the
tip sticks and releases in one jump; ``max_tip_offset`` keeps the estimated tip near the wrist
axis, leaving farther targets to the wrist.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from softact.config import require
from softact.rigid.writing.hand import HandConfig, finger_axes, forward_kinematics

if TYPE_CHECKING:
    from softact.rigid.writing.env import WritingEnvConfig

# Observation layout (see :mod:`env`): lengths in cm.
_OBS_Q = slice(0, 6)
_OBS_ERR = slice(6, 8)
_OBS_VTG = slice(8, 10)
_OBS_FINT = slice(19, 22)
_OBS_TIP_REL = slice(25, 27)
_OBS_FEXT = 28
_CM = 0.01


@dataclass(kw_only=True, frozen=True)
class ScriptedConfig:
    """Gains and limits of :class:`ScriptedController`."""

    k_p: float = 0.3
    """Fraction of the tip-to-target error (the next step's target) requested per step."""
    k_ff: float = 0.0
    """Weight of the target-velocity feed-forward ``v_tg·Δt``."""
    max_step: float = 0.0006
    """Largest requested pen displacement per step, m."""
    max_tip_offset: float = 0.0
    """Largest in-plane distance of the estimated tip from the wrist axis the tilt may request, m
    (0: no limit). The requested displacement is cut so that ``x̂_ext − x_wrist + d`` stays within
    this disc (and pulls back into it from outside); farther targets are left to the wrist's planar
    motion. Read from the observation (``x̂_ext − x_wrist``; zero for the variants without
    extrinsic perception, where the limit then only bounds ``d``)."""
    max_pad_offset: float = 0.0
    """Largest tilt of the pads the request may add to, m (0: no limit). The pad centres' heights
    ``z_i`` (from the joint angles) are fitted as ``z_i = z̄ + g·u_i``, ``g = ⅔ Σ z_i u_i``; ``|g|`` is
    the amplitude of the pads' vertical offsets, 0 for the settled symmetric grasp. The request is cut
    so that ``g/g_z + d`` stays within ``max_pad_offset/g_z`` (``g_z`` = ``tilt_gain``; pulled back onto
    it from outside). A tilt step moves the pad centres ~2.8× as far vertically as the contact points
    (the pads roll on the pen), so ``|g|`` reaches the bound a little before the sum says. While the
    tip sticks on the paper the pads slide along the pen and ``g`` keeps growing (wind-up) until the
    pen releases in one jump (up to 5 mm) and jams at a large tilt; this bounds it."""
    move_on_paper_only: bool = False
    """Request no pen displacement while the observed tip-force estimate is at or below
    ``contact_force`` (the grip term is gated separately by ``grip_on_paper_only``)."""
    deadband: float = 0.0
    """Soft deadband on the tip-to-target error, m: the error's magnitude is reduced by this much
    (to zero below it) before ``k_p`` applies."""
    translation_gain: float = 0.0
    """Radial pad motion per unit of requested pen displacement (``δr_i = g_t·d·u_i``)."""
    tilt_gain: float = 0.056
    """Vertical pad motion per unit of requested displacement (``δz_i = g_z·d·u_i``): lifting the
    pads on the side the tip should move to and lowering the others tilts the pen about the grasp,
    swinging the tip by ``L/r`` (≈ 18 for a 40 mm tip distance and 2.25 mm pen radius) times the
    pad motion; ``g_z = r/L ≈ 0.056`` is the rigid, no-slip ratio."""
    grip_force: float = 2.0
    """Pad force magnitude to hold, N (the settled grasp reads ≈ 1.8–2.1 N per pad)."""
    grip_gain: float = 0.0
    """Inward radial pad motion per step per newton of missing pad force, m/N. On the paper the tilt
    must drag the tip against its friction (``μ_tip·f_ext``, 0.06–0.3 of the tip force on a ~40 mm
    lever), and the pads' friction, on a lever of one pen radius, must carry that moment: with the
    settled ~2 N grip the pads slipped along the pen and the tip did not move (Newton backend: 0–0.4
    of 3 mm requested at μ_tip 0.06–0.3; 1.6–1.8 mm at a ~4–7 N grip). ``configs/writing_newton_bc.yaml``
    holds 3 N with 2e-4 m/N."""
    grip_on_paper_only: bool = True
    """Apply the grip term only while the observed tip-force estimate exceeds ``contact_force``. The
    estimator's tare is taken at the settled grip; squeezing harder in the air shifted its tip-force
    estimate above the wrist's touch threshold, and the wrist then crept down slowly (one trial of
    five reached the paper 20 steps late)."""
    contact_force: float = 0.05
    """Tip-force estimate above which the tip is taken to be on the paper, N (the estimator's)."""
    vertical_weight: float = 1.0
    """Weight of the vertical row (``δz_i``) against the radial one in each finger's least squares.
    The radial–vertical Jacobian of a near-vertical finger is ill-conditioned (condition number
    ~30 at the grasp): vertical pad motion costs ~10× the joint motion of radial motion. At 0 the
    vertical request is ignored and the joints take the minimum-norm radial solution."""
    regularisation: float = 1e-6
    """Damping ``λ`` of the per-finger least squares, m²/rad² (keeps it solvable at singularities)."""
    control_dt: float = 0.05
    """Policy step, s (must equal the environment's)."""
    pad_radius: float = 0.010
    """Pad sphere radius, m (:class:`tactile.TactileConfig`)."""
    hand: HandConfig = field(default_factory=HandConfig)
    """Hand kinematics and ``v_max``."""

    def __post_init__(self) -> None:
        require(self.k_p >= 0, "k_p", f"must be >= 0, got {self.k_p}")
        require(self.k_ff >= 0, "k_ff", f"must be >= 0, got {self.k_ff}")
        require(self.max_step > 0, "max_step", f"must be > 0 m, got {self.max_step}")
        require(self.max_tip_offset >= 0, "max_tip_offset", f"must be >= 0 m, got {self.max_tip_offset}")
        require(self.max_pad_offset >= 0, "max_pad_offset", f"must be >= 0 m, got {self.max_pad_offset}")
        require(self.deadband >= 0, "deadband", f"must be >= 0 m, got {self.deadband}")
        require(self.grip_force >= 0 and self.grip_gain >= 0, "grip_gain", f"grip_force and grip_gain must be >= 0, got {self.grip_force}, {self.grip_gain}")
        require(self.vertical_weight >= 0, "vertical_weight", f"must be >= 0, got {self.vertical_weight}")
        require(self.regularisation > 0, "regularisation", f"must be > 0, got {self.regularisation}")
        require(self.control_dt > 0, "control_dt", f"must be > 0 s, got {self.control_dt}")
        require(self.pad_radius > 0, "pad_radius", f"must be > 0 m, got {self.pad_radius}")


def _clip_to_disc(base: np.ndarray, d: np.ndarray, radius: float) -> np.ndarray:
    """``d (E, 2)`` cut so that ``base + d`` lies within ``radius`` of the origin (pulled back onto it from outside)."""
    goal = base + d
    n = np.linalg.norm(goal, axis=-1, keepdims=True)
    return goal * np.minimum(1.0, radius / np.maximum(n, 1e-12)) - base


def contact_jacobian(hand: HandConfig, q: np.ndarray, pad_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Contact points and their in-plane Jacobians for joint angles ``q (E, 3, 2)`` rad.

    The contact point of finger ``i`` is the point of its pad sphere whose normal is horizontal
    and inward (``−u_i``), where a vertical pen touches it.

    Returns:
        ``(points (E, 3, 3) m relative to the wrist, J (E, 3, 2, 2))`` with ``J[e, i, r, k]`` the
        rate of the point's radial (``r = 0``, along ``u_i``) and vertical (``r = 1``) position
        per unit rate of joint ``k`` (MPP, DIP), m/rad.
    """
    E = q.shape[0]
    u, w = finger_axes()
    pose = forward_kinematics(hand, np.zeros((E, 3)), q, pad_radius)
    pts = pose.pad_centre - pad_radius * u
    z = np.array([0.0, 0.0, 1.0])
    J = np.empty((E, 3, 2, 2))
    for k, joint in enumerate((pose.mpp, pose.dip)):
        v = np.cross(np.broadcast_to(w, pts.shape), pts - joint)
        J[..., 0, k] = (v * u).sum(-1)
        J[..., 1, k] = v @ z
    return pts, J


class ScriptedController:
    """Resolved-rate grasp translation towards the target, from observations only.

    Args:
        cfg: Gains and limits.
    """

    def __init__(self, cfg: ScriptedConfig | None = None) -> None:
        self.cfg = cfg or ScriptedConfig()

    def joint_increment(self, q: np.ndarray, d: np.ndarray, radial_extra: np.ndarray | None = None) -> np.ndarray:
        """Joint increments ``(E, 3, 2)`` rad moving every contact point by ``g_t·d·u_i`` (+ extra) radially, ``g_z·d·u_i`` vertically.

        Per finger ``Δq = argmin ‖J_r Δq − δr_i‖² + w_z ‖J_z Δq − δz_i‖² + λ‖Δq‖²`` with ``δr_i =
        g_t·d·u_i + radial_extra_i``, ``δz_i = g_z·d·u_i``, ``J_r``, ``J_z`` the radial and vertical
        rows of :func:`contact_jacobian` (``w_z`` = ``vertical_weight``, ``g_t``, ``g_z`` the
        translation and tilt gains).

        Args:
            q: ``(E, 3, 2)`` joint angles, rad.
            d: ``(E, 2)`` requested pen displacement in the plane, m.
            radial_extra: ``(E, 3)`` additional outward radial motion per finger, m (e.g. the grip term).
        """
        u, _ = finger_axes()
        _, J = contact_jacobian(self.cfg.hand, q, self.cfg.pad_radius)
        c = self.cfg
        jr, jz = J[..., 0, :], J[..., 1, :]
        A = jr[..., :, None] * jr[..., None, :] + c.vertical_weight * jz[..., :, None] * jz[..., None, :] + c.regularisation * np.eye(2)
        du = d @ u[:, :2].T
        dr = c.translation_gain * du
        if radial_extra is not None:
            dr = dr + radial_extra
        rhs = jr * dr[..., None] + c.vertical_weight * jz * (c.tilt_gain * du)[..., None]
        return np.linalg.solve(A, rhs[..., None])[..., 0]

    def displacement(self, obs: np.ndarray) -> np.ndarray:
        """Requested pen displacement ``(E, 2)`` m for observations ``(E, 29)``."""
        c = self.cfg
        obs = np.asarray(obs, float)
        err = obs[:, _OBS_ERR] * _CM
        vtg = obs[:, _OBS_VTG] * _CM
        if c.deadband > 0:
            ne = np.linalg.norm(err, axis=-1, keepdims=True)
            err = err * np.maximum(0.0, 1.0 - c.deadband / np.maximum(ne, 1e-12))
        d = c.k_p * err + c.k_ff * vtg * c.control_dt
        if c.max_tip_offset > 0:
            d = _clip_to_disc(obs[:, _OBS_TIP_REL] * _CM, d, c.max_tip_offset)
        if c.max_pad_offset > 0 and c.tilt_gain > 0:
            d = _clip_to_disc(self.pad_offset(obs) / c.tilt_gain, d, c.max_pad_offset / c.tilt_gain)
        if c.move_on_paper_only:
            d = np.where(obs[:, _OBS_FEXT, None] > c.contact_force, d, 0.0)
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        return d * np.minimum(1.0, c.max_step / np.maximum(n, 1e-12))

    def joint_angles(self, obs: np.ndarray) -> np.ndarray:
        """Joint angles ``(E, 3, 2)`` rad from observations ``(E, 29)``."""
        lo, hi = self.cfg.hand.lower, self.cfg.hand.upper
        return lo + np.asarray(obs, float)[:, _OBS_Q].reshape(-1, 3, 2) * (hi - lo)

    def pad_offset(self, obs: np.ndarray) -> np.ndarray:
        """Tilt of the pads ``g (E, 2)`` m from the joint angles of observations ``(E, 29)`` (see ``max_pad_offset``)."""
        u, _ = finger_axes()
        pts, _ = contact_jacobian(self.cfg.hand, self.joint_angles(obs), self.cfg.pad_radius)
        return (2.0 / 3.0) * (pts[..., 2:3] * u[:, :2]).sum(axis=-2)

    def action(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(E, 6)`` in [−1, 1] for observations ``(E, 29)`` (the env's layout)."""
        c = self.cfg
        obs = np.asarray(obs, float)
        E = obs.shape[0]
        q = self.joint_angles(obs)
        grip = -c.grip_gain * (c.grip_force - obs[:, _OBS_FINT])
        if c.grip_on_paper_only:
            grip = np.where(obs[:, _OBS_FEXT, None] > c.contact_force, grip, 0.0)
        dq = self.joint_increment(q, self.displacement(obs), grip).reshape(E, 6)
        a = dq / (c.hand.v_max * c.control_dt)
        peak = np.abs(a).max(axis=-1, keepdims=True)
        return a / np.maximum(peak, 1.0)

    __call__ = action


def controller_for_task(config: ScriptedConfig, env: WritingEnvConfig) -> ScriptedController:
    """The scripted controller of ``config`` with the task's policy step, hand and pad radius."""
    return ScriptedController(dataclasses.replace(config, control_dt=env.control_dt, hand=env.hand, pad_radius=env.tactile.pad_radius))
