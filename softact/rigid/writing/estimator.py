"""Extrinsic contact estimation: pen axis ``p_obj``, pen-tip contact ``x_ext`` and force ``f_ext``.

Inputs are only what a real hand measures: tactile contact positions and normal force vectors
of the three pads, joint angles, rates and targets with the identified PD gains (so the joint
torques), finger kinematics, the plane height and nominal pen properties. Per step:

1. **Axis direction.** Normal forces on a cylinder are perpendicular to its axis, and the pad
   contacts, moved inward by the pen radius along their force directions, lie on the axis. The
   direction minimises ``Σ w_n (p·f̂_i)² − w_s Σ (p·(y_i − ȳ))² + λ (1 − (p·p_prev)²)`` over unit
   ``p``, i.e. ``pᵀ A p`` with ``A = w_n Σ f̂_i f̂_iᵀ − w_s Σ (y_i − ȳ)(y_i − ȳ)ᵀ + λ (I − p_prev p_prevᵀ)``
   (the prior penalises the squared sine of the angle to the previous estimate, a quadratic form;
   ``λ‖p − p_prev‖² = 2λ(1 − p·p_prev)`` is linear in ``p`` and is not used): the smallest
   eigenvector of ``A`` (closed form, batched), signed towards ``p_prev``.
2. **Axis point.** ``a`` = mean of the axis points ``y_i``.
3. **Forces.** Linear least squares over the three pad forces (normal and friction), the tip
   normal force and the tip friction, subject to: each pad force's normal component equals the
   tactile reading, each finger's joint torques ``J_iᵀ F_i = Kp (q* − q) − Kd q̇ − I q̈``, the pen's force
   balance with its nominal weight, and its moment balance about the tip.
   The raw tip force at grasp time (tip known to be unloaded) is stored as an offset and
   subtracted afterwards (a tare), which absorbs the unknown pen mass.
4. **Tip.** ``x_ext = a + ℓ p``; while ``f_ext`` exceeds ``contact_force`` the tip is on the paper,
   so ``ℓ`` is re-estimated from the plane height (the grasp offset along the pen is unknown and
   starts at its nominal value). With no pad in contact there is no axis point: the previous
   ``x_ext`` is held (as ``p`` is), and ``Estimate.x_valid`` is false; before any contact since a
   reset the centroid of the three pad-sphere centres stands in for ``a``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from softact.config import require
from softact.rigid.writing.hand import HandConfig, HandPose, cross, finger_axes
from softact.rigid.writing.sim import GRAVITY
from softact.rigid.writing.tactile import TactileFrame


@dataclass(kw_only=True, frozen=True)
class EstimatorConfig:
    """Nominal pen properties and weights of the estimator."""

    pen_radius: float = 0.00225
    """Nominal pen radius, m (the middle of the randomised range)."""
    pen_mass: float = 0.022
    """Nominal pen mass, kg."""
    pen_length: float = 0.14
    """Pen length, m."""
    tip_length: float = 0.04
    """Nominal distance from the pad contacts to the tip along the pen, m."""
    normal_weight: float = 1.0
    """Weight ``w_n`` of the perpendicularity of pad forces to the axis."""
    spread_weight: float = 0.0
    """Weight ``w_s`` (1/m²) rewarding the spread of axis points along the axis. Off by default:
    the tactile centroids scatter about a millimetre around the pen, which tilted the estimate
    by several degrees when the three contacts sit at one height."""
    prior_weight: float = 0.05
    """Weight ``λ`` keeping the direction near the previous estimate."""
    tactile_weight: float = 0.01
    """Weight of the rows equating each pad force's normal component to its tactile magnitude. The
    joint torques determine the in-plane pad forces, but a pad's vertical force only weakly (the
    horizontal levers from the joints to the contact are 6–22 mm), while the tactile magnitude is
    biased (vector sum over a curved pad, per-taxel saturation, threshold and dead zones). Under
    random finger motion (tip friction free) the 90th-percentile tip-force error is 0.15 N (NumPy)
    / 0.31 N (Newton) at 0.01, 0.20 / 0.49 N at 0.03 and 1.1 / 1.8 N at 0.1 (``docs/writing.md``)."""
    torque_lever: float = 0.05
    """Length used to scale torque rows into newtons, m."""
    tip_friction_weight: float = 0.003
    """Regularisation of the tip friction unknowns (rows ``w·t = 0``; the force-balance rows have
    weight 1). Only keeps the system solvable: while the tilting fingers drag the tip over the paper
    its friction is ``μ_tip·f_ext`` (0.06–0.3 of the tip force), and a strong zero-friction prior
    (0.3, the earlier default) was resolved through the poorly determined vertical pad forces: it
    under-read the tip force by 1.2 N on the Newton backend and 1.0 N on the NumPy backend under the
    scripted controller (tested with exact synthetic loads)."""
    contact_force: float = 0.05
    """Estimated tip force above which the tip is taken to be on the paper, N."""
    length_smoothing: float = 0.5
    """Blend factor of the re-estimated tip length per step (1 = replace)."""
    lever_point: Literal["pressure_centre", "mean"] = "pressure_centre"
    """Point of application of each pad force in the torque and moment rows: the tactile centre of
    pressure (force-weighted taxel mean), or the unweighted mean of the active taxels (the
    observation ``x_int``). The tip force is the small difference of large pad forces: an error of
    1 mm in a contact's height along the finger moves the estimated tip force by ~0.4 N per finger
    at a 2 N grip, and the unweighted mean strays from the force centroid when the patch is lopsided."""
    lever_depth: float | None = None
    """Depth below the tactile contact point, along the pad force, at which each pad force acts in
    the torque and moment rows, m. The taxel positions are hemisphere centres; a force acting on the
    pen's surface (where the pad surface, the envelope of the taxel tops, touches it) acts one taxel
    radius further in. That is the Newton backend's contact (its pad sphere has radius pad + taxel
    radius): there the centre of pressure sat 0.39 mm (median) from Newton's contact point, and
    referring the levers to the surface halved the tip-force error under the scripted controller
    (mean 0.14 → 0.08 N; 0.40 → 0.23 N at a 4 N grip). The NumPy backend's penalty forces are referred
    to the taxel centres (0: its error rose from 0.065 to 0.090 N with one taxel radius). None: the
    environment picks its backend's value (the taxel radius, or 0)."""
    pd_position_delay: float | None = None
    """Age of the joint angle inside the actuator's position term, s: the estimated PD torque is
    ``Kp (q* − (q − delay·q̇)) − Kd q̇ − I q̈``. 0 for an actuator implicit in position (the NumPy
    backend's joint); one physics step for MuJoCo's ``implicitfast`` integrator (the Newton backend),
    whose position term uses the angle at the start of the step. None: the environment picks the
    value of its backend (0, or the Newton backend's physics step)."""

    def __post_init__(self) -> None:
        for n in ("pen_radius", "pen_mass", "pen_length", "tip_length", "torque_lever"):
            require(getattr(self, n) > 0, n, f"must be > 0, got {getattr(self, n)}")
        require(0 < self.length_smoothing <= 1, "length_smoothing", f"must be in (0, 1], got {self.length_smoothing}")
        require(np.isfinite(self.normal_weight) and self.normal_weight > 0, "normal_weight", f"must be finite and > 0, got {self.normal_weight}")
        # Negative weights flip the sign of their term: a negative prior_weight makes the smallest
        # eigenvector the one farthest from the previous axis, a negative tactile weight is squared away.
        for n in ("spread_weight", "prior_weight", "tactile_weight", "tip_friction_weight", "contact_force"):
            v = getattr(self, n)
            require(np.isfinite(v) and v >= 0, n, f"must be finite and >= 0, got {v}")
        require(self.lever_point in ("pressure_centre", "mean"), "lever_point", f"must be 'pressure_centre' or 'mean', got {self.lever_point!r}")
        require(self.lever_depth is None or self.lever_depth >= 0, "lever_depth", f"must be >= 0 m or None, got {self.lever_depth}")
        require(self.pd_position_delay is None or self.pd_position_delay >= 0, "pd_position_delay", f"must be >= 0 s or None, got {self.pd_position_delay}")


@dataclass(frozen=True)
class Estimate:
    """Estimator output for a batch.

    Attributes:
        p_obj: ``(E, 3)`` unit pen axis (back to tip). x_ext: ``(E, 3)`` tip contact, m.
        f_ext: ``(E,)`` tip normal force, N (>= 0). in_contact: ``(E,)`` tip on the paper.
        pad_force: ``(E, 3, 3)`` estimated total force of each pad on the pen, N.
        x_valid: ``(E,)`` true where ``x_ext`` comes from this step's pad contacts; false where no
            pad is in contact and ``x_ext`` is the held previous estimate.
    """

    p_obj: np.ndarray
    x_ext: np.ndarray
    f_ext: np.ndarray
    in_contact: np.ndarray
    pad_force: np.ndarray
    x_valid: np.ndarray


class ExtrinsicEstimator:
    """Batched estimator with per-environment memory (previous axis, tip length, tip position).

    Args:
        cfg: Settings. hand: Hand (gains and kinematics). num_envs: Batch size.
        taxel_radius: Taxel hemisphere radius, m (contacts are at taxel centres).
        plane_height: Paper height, m.
    """

    def __init__(self, cfg: EstimatorConfig, hand: HandConfig, num_envs: int, taxel_radius: float, plane_height: float) -> None:
        self.cfg, self.hand, self.E = cfg, hand, num_envs
        self.offset = cfg.pen_radius + taxel_radius
        self.z_plane = plane_height
        self.kp = np.asarray(hand.kp, float).reshape(3, 2)
        self.kd = np.asarray(hand.kd, float).reshape(3, 2)
        self.p_prev = np.tile([0.0, 0.0, -1.0], (num_envs, 1))
        self.length = np.full(num_envs, cfg.tip_length)
        self.bias = np.zeros(num_envs)
        self.x_prev = np.full((num_envs, 3), np.nan)
        """Last tip estimate from pad contacts, m (NaN until the first contact after a reset)."""

    def reset(self, mask: np.ndarray | None = None, p_prior: np.ndarray | None = None) -> None:
        """Restore the prior ``p_prior`` (default ``[0, 0, −1]``) and nominal tip length, forget the held tip, where ``mask``."""
        mask = np.ones(self.E, bool) if mask is None else mask
        prior = np.array([0.0, 0.0, -1.0]) if p_prior is None else p_prior
        self.p_prev[mask] = prior
        self.length[mask] = self.cfg.tip_length
        self.bias[mask] = 0.0
        self.x_prev[mask] = np.nan

    def update(
        self, frame: TactileFrame, pose: HandPose, q: np.ndarray, qd: np.ndarray, q_target: np.ndarray,
        mask: np.ndarray | None = None, tare: np.ndarray | None = None, qdd: np.ndarray | None = None,
    ) -> Estimate:
        """One estimate from a tactile frame ``(E, 3)`` pads and the finger state ``(E, 3, 2)``.

        Args:
            mask: ``(E,)`` bool; only these environments update their memory (default all).
            qdd: ``(E, 3, 2)`` joint accelerations, rad/s² (from encoder differencing); when given,
                the joint torque rows include the inertial term ``−I q̈``.
            tare: ``(E,)`` bool; these environments are known to have no tip force now (the pen
                was just grasped above or at the paper), so their raw force estimate becomes the
                offset subtracted from later ones. This absorbs the unknown pen mass.
        """
        cfg, E = self.cfg, self.E
        mag = frame.magnitude
        contact = frame.in_contact & frame.valid
        fhat = frame.force / np.maximum(mag, 1e-12)[..., None]
        fhat = np.where(contact[..., None], fhat, 0.0)
        y = frame.position + self.offset * fhat
        w = contact.astype(float)
        count = w.sum(-1)
        ybar = (w[..., None] * y).sum(1) / np.maximum(count, 1)[:, None]
        dy = (y - ybar[:, None]) * w[..., None]
        A = cfg.normal_weight * np.einsum("efi,efj->eij", fhat, fhat) - cfg.spread_weight * np.einsum("efi,efj->eij", dy, dy)
        pp = self.p_prev
        A = A + cfg.prior_weight * (np.eye(3) - pp[:, :, None] * pp[:, None, :])
        _, vecs = np.linalg.eigh(A)
        p = vecs[:, :, 0]
        p = p * np.sign((p * pp).sum(-1, keepdims=True) + 1e-12)
        ok = count >= 2
        p = np.where(ok[:, None], p, pp)
        a = np.where((count >= 1)[:, None], ybar, np.nan)

        x_tip = a + self.length[:, None] * p
        M, b = self.force_system(frame, pose, q, qd, q_target, a, p, x_tip, qdd)
        sol = np.linalg.solve(M.transpose(0, 2, 1) @ M + 1e-9 * np.eye(M.shape[-1]), (M.transpose(0, 2, 1) @ b[..., None]))[..., 0]
        raw = sol[:, 9]
        if tare is not None:
            self.bias = np.where(tare, raw, self.bias)
        f_ext = np.maximum(raw - self.bias, 0.0)
        tip_on = f_ext > cfg.contact_force
        new_len = (self.z_plane - a[:, 2]) / np.minimum(p[:, 2], -1e-3)
        upd = tip_on & np.isfinite(new_len)
        length = np.where(upd, self.length + cfg.length_smoothing * (new_len - self.length), self.length)
        m = np.ones(E, bool) if mask is None else np.asarray(mask, bool)
        self.length = np.where(m, length, self.length)
        self.p_prev = np.where(m[:, None], p, self.p_prev)
        x_new = a + length[:, None] * p
        x_valid = np.isfinite(x_new).all(-1)
        # No pad in contact: hold the last tip estimate (as p is held); before any contact since the
        # reset, the pad-sphere centroid (the fingers surround the pen) stands in for the axis point.
        fallback = np.where(np.isfinite(self.x_prev), self.x_prev, pose.pad_centre.mean(1) + length[:, None] * p)
        x_ext = np.where(x_valid[:, None], x_new, fallback)
        self.x_prev = np.where((m & x_valid)[:, None], x_new, self.x_prev)
        return Estimate(p_obj=p, x_ext=x_ext, f_ext=f_ext, in_contact=tip_on, pad_force=sol[:, :9].reshape(E, 3, 3), x_valid=x_valid)

    def lever_points(self, frame: TactileFrame) -> np.ndarray:
        """``(E, 3, 3)`` point of application of each pad force, m: the tactile centre of pressure (or the
        active-taxel mean, ``lever_point``) moved ``lever_depth`` along the pad's force direction."""
        cfg = self.cfg
        point = frame.pressure_centre if cfg.lever_point == "pressure_centre" else frame.position
        contact = frame.in_contact & frame.valid
        fhat = frame.force / np.maximum(frame.magnitude, 1e-12)[..., None]
        fhat = np.where(contact[..., None], fhat, 0.0)
        return point + (cfg.lever_depth or 0.0) * fhat

    def force_system(self, frame: TactileFrame, pose: HandPose, q: np.ndarray, qd: np.ndarray, q_target: np.ndarray,
                     a: np.ndarray, p: np.ndarray, x_tip: np.ndarray, qdd: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``M (E, R, 12)`` and right-hand side ``b (E, R)`` of the force least squares.

        Unknowns: the three pad forces on the pen (N), the tip normal force (N) and the tip
        friction (x, y; N). Row groups: pad normal components, zero-force pins for pads out of
        contact, joint torques (scaled by ``1/torque_lever``), force balance, moment balance about
        ``x_tip`` (scaled), tip-friction regularisation.
        """
        cfg, E = self.cfg, self.E
        mag = frame.magnitude
        contact = frame.in_contact & frame.valid
        fhat = frame.force / np.maximum(mag, 1e-12)[..., None]
        fhat = np.where(contact[..., None], fhat, 0.0)
        w = contact.astype(float)
        point = self.lever_points(frame)
        # Force least squares: unknowns [F0, F1, F2 (3 each), f_ext, t_x, t_y].
        rows: list[np.ndarray] = []
        rhs: list[np.ndarray] = []
        n_unk = 12

        def add(row: np.ndarray, b: np.ndarray) -> None:
            rows.append(row)
            rhs.append(b)

        _, waxis = finger_axes()
        delay = cfg.pd_position_delay or 0.0
        tau_pd = self.kp * (q_target - (q - delay * qd)) - self.kd * qd
        if qdd is not None:
            tau_pd = tau_pd - self.hand.joint_inertia * qdd
        L = cfg.torque_lever
        for f in range(3):
            sl = slice(3 * f, 3 * f + 3)
            r = np.zeros((E, n_unk))
            r[:, sl] = fhat[:, f]
            # Pads in contact: the force's normal component equals the tactile magnitude (weighted).
            add(r * (cfg.tactile_weight * w[:, f, None]), cfg.tactile_weight * mag[:, f] * w[:, f])
            # Pads without contact: force pinned to zero by three strong rows.
            for k in range(3):
                r0 = np.zeros((E, n_unk))
                r0[:, 3 * f + k] = 10.0 * (1 - w[:, f])
                add(r0, np.zeros(E))
            for j, joint in enumerate((pose.mpp, pose.dip)):
                r1 = np.zeros((E, n_unk))
                lever = cross(np.broadcast_to(waxis[f], (E, 3)), point[:, f] - joint[:, f])
                r1[:, sl] = lever / L * w[:, f, None]
                add(r1, tau_pd[:, f, j] / L * w[:, f])
        weight = cfg.pen_mass * GRAVITY
        for k in range(3):
            r2 = np.zeros((E, n_unk))
            for f in range(3):
                r2[:, 3 * f + k] = 1.0
            if k == 2:
                r2[:, 9] = 1.0
            else:
                r2[:, 10 + k] = 1.0
            add(r2, np.full(E, weight if k == 2 else 0.0))
        centre = a + (self.length[:, None] - cfg.pen_length / 2) * p
        grav_moment = cross(centre - x_tip, np.tile([0.0, 0.0, -weight], (E, 1)))
        for k in range(3):
            r3 = np.zeros((E, n_unk))
            for f in range(3):
                rvec = point[:, f] - x_tip
                # (r × F)_k = Σ_j eps_kij r_i F_j
                sk = _skew_rows(rvec)[:, k]
                r3[:, 3 * f: 3 * f + 3] = sk / L
            add(r3, -grav_moment[:, k] / L)
        for k in range(2):
            r4 = np.zeros((E, n_unk))
            r4[:, 10 + k] = cfg.tip_friction_weight
            add(r4, np.zeros(E))
        M = np.stack(rows, axis=1)
        b = np.stack(rhs, axis=1)
        return np.nan_to_num(M), np.nan_to_num(b)


def _skew_rows(r: np.ndarray) -> np.ndarray:
    """``(E, 3, 3)`` matrix ``S`` with ``S @ F = r × F``."""
    z = np.zeros(r.shape[0])
    return np.stack([np.stack([z, -r[:, 2], r[:, 1]], -1), np.stack([r[:, 2], z, -r[:, 0]], -1), np.stack([-r[:, 1], r[:, 0], z], -1)], 1)
