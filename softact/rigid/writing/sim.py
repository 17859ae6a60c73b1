"""Batched rigid-body simulator of the writing hand, the pen and the paper (NumPy; not Newton).

What it simulates, per environment (all arrays carry a leading batch dimension ``E``):

* the pen: a rigid capsule (mass, radius randomised; length ``pen_length``) with a spherical
  tip, 6 DoF, integrated by linearly implicit Euler (the contact stiffness and damping matrices
  are assembled every step, so stiff penalty contacts are stable at millisecond steps);
* three fingertip pads, each 128 taxel hemispheres (:mod:`tactile`) in penalty contact with the
  pen body, plus one stick–slip friction anchor per pad (static and sliding coefficients);
* the pen tip against the plane ``z = z_plane``: penalty normal force and a stick–slip anchor;
* six PD joints (:func:`joints.pd_joint_step`, implicit in the PD terms, contact torques explicit)
  with joint limits; the wrist is kinematic (velocity-commanded, translation only);
* each taxel's mass–spring–damper sensor driven by the normal component of its contact force.

The environment talks to it only through :class:`WritingSim`'s ``reset`` / ``set_targets`` /
``set_wrist_velocity`` / ``advance`` / ``ground_truth`` / ``taxel_world`` — the interface a
Newton-based backend would implement (see ``docs/writing.md``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softact.config import require
from softact.rigid.writing.hand import HandConfig, cross, HandPose, forward_kinematics, grasp_angles, grasp_drop, joint_torques, point_velocity, finger_axes
from softact.rigid.writing.joints import pd_joint_step
from softact.rigid.writing.tactile import TactileConfig, TaxelSensors, capsule_penetration, taxel_layout

GRAVITY = 9.81
_PARAM_FIELDS = ("mass", "radius", "grasp_offset", "tip_height", "mu_static", "mu_sliding", "mu_tip")
_STATE_FIELDS = ("wrist", "wrist_vel", "q", "qd", "qdd", "q_target", "pen_c", "pen_R", "pen_v", "pen_w", "time")
_TRUTH_FIELDS = ("pen_axis", "tip", "tip_force", "pen_centre", "finger_force", "finger_normal", "finger_point")



@dataclass(kw_only=True, frozen=True)
class RandomisationConfig:
    """Domain randomisation ranges (Table C3 of the paper); each is ``(low, high)``."""

    pen_mass: tuple[float, float] = (0.012, 0.032)
    """Pen mass, kg."""
    pen_diameter: tuple[float, float] = (0.003, 0.006)
    """Pen diameter, m."""
    grasp_longitudinal: tuple[float, float] = (-0.006, 0.004)
    """Offset of the grasp point along the pen from its nominal place, m (positive: further from the tip)."""
    grasp_vertical: tuple[float, float] = (0.0, 0.015)
    """Initial height of the pen tip above the paper, m."""
    finger_static_friction: tuple[float, float] = (0.5, 1.0)
    """Fingertip static friction coefficient."""
    finger_sliding_friction: tuple[float, float] = (0.3, 0.7)
    """Fingertip sliding friction coefficient (clipped to at most the static one)."""
    tip_friction: tuple[float, float] = (0.06, 0.3)
    """Pen-tip friction coefficient on the paper (static = sliding)."""

    def __post_init__(self) -> None:
        for f in ("pen_mass", "pen_diameter", "grasp_longitudinal", "grasp_vertical", "finger_static_friction", "finger_sliding_friction", "tip_friction"):
            lo, hi = getattr(self, f)
            require(lo <= hi, f, f"low must be <= high, got ({lo}, {hi})")
        require(self.pen_mass[0] > 0 and self.pen_diameter[0] > 0, "pen_mass", "pen mass and diameter ranges must be positive")
        require(self.grasp_vertical[0] >= 0, "grasp_vertical", "tip height range must be >= 0 m")


@dataclass(kw_only=True, frozen=True)
class SimConfig:
    """Physics of the writing scene."""

    dt: float = 0.002
    """Physics step, s (2 ms was checked stable for the default stiffnesses)."""
    pen_length: float = 0.14
    """Pen length, m."""
    tip_radius: float = 0.0005
    """Radius of the spherical pen tip, m."""
    cone_length: float = 0.012
    """Length of the tapered tip region the fingers cannot touch, m."""
    nominal_grasp_length: float = 0.04
    """Nominal distance from the grasp (pad contact) height to the tip along the pen, m."""
    grasp_distal_angle: float = 0.1
    """Absolute distal-link angle of the initial grasp, rad."""
    initial_penetration: float = 0.0002
    """Initial taxel penetration into the pen at the grasp, m."""
    squeeze: float = 0.0006
    """Extra inward pad travel commanded beyond the initial grasp, m (sets the grip force)."""
    settle_time: float = 0.5
    """Time simulated after reset with a fixed wrist before the first observation, s (long enough
    for the finger transients to die out: the estimator tares its force offset at that moment)."""
    plane_height: float = 0.0
    """Height of the paper, m."""
    plane_stiffness: float = 3000.0
    """Penalty stiffness of the pen tip on the paper, N/m."""
    plane_damping: float = 3.0
    """Penalty damping of the pen tip on the paper, N·s/m."""
    friction_stiffness: float = 2000.0
    """Stiffness of the stick–slip friction anchors (pads and tip), N/m."""
    friction_damping: float = 1.0
    """Damping of stuck friction anchors, N·s/m."""
    axial_inertia_factor: float = 1.0
    """Multiplier on the pen's axial (roll) inertia ``m r²/2``."""

    def __post_init__(self) -> None:
        for n in ("dt", "pen_length", "tip_radius", "nominal_grasp_length", "plane_stiffness", "friction_stiffness", "axial_inertia_factor"):
            require(getattr(self, n) > 0, n, f"must be > 0, got {getattr(self, n)}")
        require(self.settle_time >= self.dt, "settle_time", f"must be at least one physics step ({self.dt} s), got {self.settle_time}")
        for n in ("cone_length", "initial_penetration", "squeeze", "plane_damping", "friction_damping"):
            require(getattr(self, n) >= 0, n, f"must be >= 0, got {getattr(self, n)}")
        require(self.nominal_grasp_length > self.cone_length + 0.01, "nominal_grasp_length", "must exceed cone_length + 10 mm (pads need room above the tip cone)")


@dataclass
class PenParams:
    """Per-environment randomised parameters, each ``(E,)``."""

    mass: np.ndarray
    radius: np.ndarray
    grasp_offset: np.ndarray
    tip_height: np.ndarray
    mu_static: np.ndarray
    mu_sliding: np.ndarray
    mu_tip: np.ndarray

    @staticmethod
    def sample(rng: np.random.Generator, n: int, dr: RandomisationConfig) -> PenParams:
        """Draw ``n`` parameter sets uniformly from the ranges."""
        u = lambda r: rng.uniform(r[0], r[1], n)  # noqa: E731
        mu_s = u(dr.finger_static_friction)
        return PenParams(
            mass=u(dr.pen_mass), radius=u(dr.pen_diameter) / 2, grasp_offset=u(dr.grasp_longitudinal), tip_height=u(dr.grasp_vertical),
            mu_static=mu_s, mu_sliding=np.minimum(u(dr.finger_sliding_friction), mu_s), mu_tip=u(dr.tip_friction),
        )


@dataclass
class GroundTruth:
    """Simulator truth after a step (the environment may use it for rewards, never for observations).

    Attributes:
        pen_axis: ``(E, 3)`` unit vector from pen back to tip (``p_obj``).
        tip: ``(E, 3)`` pen-tip contact point (lowest point of the tip sphere), m (``x_ext``).
        tip_force: ``(E,)`` normal force of the paper on the tip, N (``f_ext``).
        pen_centre: ``(E, 3)`` centre of mass, m.
        finger_force: ``(E, 3, 3)`` total force of each pad on the pen (normal + friction), N.
        finger_normal: ``(E, 3)`` normal force magnitude of each pad, N.
        finger_point: ``(E, 3, 3)`` force-weighted contact centroid on each pad, m.
    """

    pen_axis: np.ndarray
    tip: np.ndarray
    tip_force: np.ndarray
    pen_centre: np.ndarray
    finger_force: np.ndarray
    finger_normal: np.ndarray
    finger_point: np.ndarray


def initial_configuration(hand: HandConfig, tac: TactileConfig, cfg: SimConfig, p: PenParams) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Start of an episode before settling: the pads closed on a vertical pen by geometry.

    Shared by both simulator backends. The pen hangs vertically (``p_obj = [0, 0, −1]``) with
    its tip ``p.tip_height`` above the paper; the pads touch it ``initial_penetration`` deep at
    the height ``nominal_grasp_length − p.grasp_offset`` above the tip; the joint targets lie
    ``squeeze`` further inward (the grip force).

    Returns:
        ``(q0 (E, 3, 2) rad, q_target (E, 3, 2) rad, wrist (E, 3) m, pen_centre (E, 3) m)``.
    """
    E = p.mass.shape[0]
    rt = tac.taxel_radius
    q0 = np.zeros((E, 3, 2))
    qt = np.zeros((E, 3, 2))
    wrist = np.zeros((E, 3))
    pen_c = np.zeros((E, 3))
    for e in range(E):
        reach0 = hand.base_radius - (p.radius[e] + rt - cfg.initial_penetration)
        q0[e] = grasp_angles(hand, reach0, cfg.grasp_distal_angle, tac.pad_radius)
        qt[e] = grasp_angles(hand, reach0 + cfg.squeeze, cfg.grasp_distal_angle, tac.pad_radius)
        drop = grasp_drop(hand, q0[e, 0], tac.pad_radius)
        tip_z = cfg.plane_height + p.tip_height[e]
        wrist[e] = [0.0, 0.0, tip_z + cfg.nominal_grasp_length - p.grasp_offset[e] + drop]
        pen_c[e] = [0.0, 0.0, tip_z + cfg.pen_length / 2]
    return q0, qt, wrist, pen_c


def _skew(r: np.ndarray) -> np.ndarray:
    z = np.zeros(r.shape[:-1])
    return np.stack([np.stack([z, -r[..., 2], r[..., 1]], -1), np.stack([r[..., 2], z, -r[..., 0]], -1), np.stack([-r[..., 1], r[..., 0], z], -1)], -2)


def _rodrigues(phi: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(phi, axis=-1)
    k = phi / np.maximum(angle, 1e-15)[..., None]
    kx = _skew(k)
    s, c = np.sin(angle)[..., None, None], np.cos(angle)[..., None, None]
    return np.eye(3) + s * kx + (1 - c) * kx @ kx


def _orthonormalise(R: np.ndarray) -> np.ndarray:
    """Gram–Schmidt on the columns, keeping the pen axis (column 2) direction."""
    z = R[..., :, 2] / np.linalg.norm(R[..., :, 2], axis=-1, keepdims=True)
    x = R[..., :, 0] - (R[..., :, 0] * z).sum(-1, keepdims=True) * z
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = cross(z, x)
    return np.stack([x, y, z], axis=-1)


def _generalise(r: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Generalised 6×6 stiffness ``Σ G K Gᵀ`` of 3×3 point stiffnesses ``k (E, K, 3, 3)`` at offsets ``r (E, K, 3)``."""
    s = _skew(r)
    ks = k @ s.transpose(0, 1, 3, 2)
    top = np.concatenate([k, ks], axis=-1)
    bot = np.concatenate([s @ k, s @ ks], axis=-1)
    return np.concatenate([top, bot], axis=-2).sum(axis=1)


@dataclass
class _Anchor:
    active: np.ndarray
    pen_local: np.ndarray
    other_local: np.ndarray


@dataclass
class SimState:
    """Mutable state of all environments (see :class:`WritingSim`)."""

    wrist: np.ndarray
    wrist_vel: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_target: np.ndarray
    pen_c: np.ndarray
    pen_R: np.ndarray
    pen_v: np.ndarray
    pen_w: np.ndarray
    fingers: _Anchor
    tip: _Anchor
    time: np.ndarray = field(default_factory=lambda: np.zeros(0))
    qdd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    """Joint acceleration over the last physics step, rad/s² (what 500 Hz encoder differencing gives)."""


class WritingSim:
    """Batched simulator of ``num_envs`` writing scenes.

    Args:
        num_envs: Batch size ``E``.
        hand: Hand geometry and joint dynamics.
        tactile: Pad geometry and taxel sensors.
        sim: Physics parameters.
        randomisation: Domain randomisation ranges.
    """

    def __init__(self, num_envs: int, hand: HandConfig, tactile: TactileConfig, sim: SimConfig, randomisation: RandomisationConfig) -> None:
        require(num_envs >= 1, "num_envs", f"must be >= 1, got {num_envs}")
        self._setup(num_envs, hand, tactile, sim, randomisation, PenParams.sample(np.random.default_rng(0), num_envs, randomisation))

    def _setup(self, num_envs: int, hand: HandConfig, tactile: TactileConfig, sim: SimConfig, randomisation: RandomisationConfig, params: PenParams) -> None:
        self.E = num_envs
        self.hand, self.tac, self.cfg, self.dr = hand, tactile, sim, randomisation
        self.taxel_local, self.taxel_normal_local = taxel_layout(tactile)
        self._w = finger_axes()[1]
        self.kp = np.asarray(hand.kp, float).reshape(3, 2)
        self.kd = np.asarray(hand.kd, float).reshape(3, 2)
        self.sensors = TaxelSensors(tactile, (num_envs, 3, tactile.num_taxels), sim.dt)
        self.readings = np.zeros((num_envs, 3, tactile.num_taxels))
        self.params = params
        self.state = self._initial_state()
        self.truth: GroundTruth | None = None

    # ----------------------------------------------------------------- reset
    def _initial_state(self) -> SimState:
        E = self.E
        q0, qt, wrist, pen_c = initial_configuration(self.hand, self.tac, self.cfg, self.params)
        R = np.tile(np.diag([1.0, -1.0, -1.0]), (E, 1, 1))  # pen axis (local z) points down: p_obj = [0, 0, -1]
        return SimState(
            wrist=wrist, wrist_vel=np.zeros((E, 3)), q=q0, qd=np.zeros((E, 3, 2)), q_target=qt, pen_c=pen_c, pen_R=R,
            pen_v=np.zeros((E, 3)), pen_w=np.zeros((E, 3)),
            fingers=_Anchor(np.zeros((E, 3), bool), np.zeros((E, 3, 3)), np.zeros((E, 3, 3))),
            tip=_Anchor(np.zeros(E, bool), np.zeros((E, 3)), np.zeros((E, 3))), time=np.zeros(E), qdd=np.zeros((E, 3, 2)),
        )

    def reset(self, rng: np.random.Generator, mask: np.ndarray | None = None) -> None:
        """Re-draw parameters and reset the environments where ``mask`` (``(E,)`` bool) is true, then settle.

        The settle phase (``settle_time`` with the wrist still and the fingers at their squeeze
        targets) runs in a scratch simulator holding only the reset environments, so its cost
        scales with their number; the others are not advanced.
        """
        mask = np.ones(self.E, bool) if mask is None else np.asarray(mask, bool)
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return
        fresh = PenParams.sample(rng, idx.size, self.dr)
        sub = WritingSim.__new__(WritingSim)
        sub._setup(idx.size, self.hand, self.tac, self.cfg, self.dr, fresh)
        for _ in range(int(round(self.cfg.settle_time / self.cfg.dt))):
            sub._substep()
        for f in _PARAM_FIELDS:
            getattr(self.params, f)[idx] = getattr(fresh, f)
        for name in _STATE_FIELDS:
            getattr(self.state, name)[idx] = getattr(sub.state, name)
        for anc in ("fingers", "tip"):
            for f in ("active", "pen_local", "other_local"):
                getattr(getattr(self.state, anc), f)[idx] = getattr(getattr(sub.state, anc), f)
        self.sensors.state[idx] = sub.sensors.state
        self.readings[idx] = sub.readings
        assert sub.truth is not None
        if self.truth is None:
            self.truth = GroundTruth(**{f: np.zeros((self.E, *getattr(sub.truth, f).shape[1:])) for f in _TRUTH_FIELDS})
        for f in _TRUTH_FIELDS:
            getattr(self.truth, f)[idx] = getattr(sub.truth, f)

    # ------------------------------------------------------------- commands
    def set_targets(self, q_target: np.ndarray) -> None:
        """Set joint targets ``(E, 3, 2)`` rad (clipped to the joint limits)."""
        self.state.q_target = np.clip(q_target, self.hand.lower, self.hand.upper)

    def set_wrist_velocity(self, v: np.ndarray) -> None:
        """Set the wrist translation velocity ``(E, 3)`` m/s held until changed."""
        self.state.wrist_vel = np.asarray(v, float).copy()

    def advance(self, duration: float) -> None:
        """Simulate ``duration`` seconds (rounded to whole physics steps) for every environment."""
        for _ in range(max(1, int(round(duration / self.cfg.dt)))):
            self._substep()

    # -------------------------------------------------------------- queries
    def pose(self) -> HandPose:
        """Current forward kinematics of the hand."""
        return forward_kinematics(self.hand, self.state.wrist, self.state.q, self.tac.pad_radius)

    def taxel_world(self, pose: HandPose | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Taxel centres and normals in the world, each ``(E, 3, T, 3)``."""
        pose = self.pose() if pose is None else pose
        rT = pose.pad_rot.transpose(0, 1, 3, 2)
        pos = pose.pad_centre[:, :, None, :] + self.taxel_local @ rT
        nrm = self.taxel_normal_local @ rT
        return pos, nrm

    def ground_truth(self) -> GroundTruth:
        """Truth of the last physics step."""
        assert self.truth is not None
        return self.truth

    def pen_axis(self) -> np.ndarray:
        """``(E, 3)`` unit pen axis (back to tip)."""
        return self.state.pen_R[:, :, 2]

    # ---------------------------------------------------------------- physics
    def _substep(self) -> None:
        s, cfg, tac, p = self.state, self.cfg, self.tac, self.params
        dt = cfg.dt
        E = self.E
        pose = self.pose()
        X, Nt = self.taxel_world(pose)  # (E,3,T,3)
        axis = s.pen_R[:, :, 2]
        half = cfg.pen_length / 2
        seg_a = s.pen_c - half * axis
        seg_b = s.pen_c + (half - cfg.cone_length) * axis
        Xf = X.reshape(E, -1, 3)
        depth, direc = capsule_penetration(Xf, seg_a, seg_b, p.radius, tac.taxel_radius)
        wrist_vel = s.wrist_vel
        # Only taxels in contact take part; per-env and per-pad sums are one-hot matrix products.
        T = tac.num_taxels
        ei, ki = np.nonzero(depth > 0)
        fi = ki // T
        n = ei.size
        xa, da, dep = Xf[ei, ki], direc[ei, ki], depth[ei, ki]
        na = Nt.reshape(E, -1, 3)[ei, ki]
        wa = self._w[fi]
        va = wrist_vel[ei] + s.qd[ei, fi, 0][:, None] * cross(wa, xa - pose.mpp[ei, fi]) + s.qd[ei, fi, 1][:, None] * cross(wa, xa - pose.dip[ei, fi])
        ra = xa - s.pen_c[ei]
        vp = s.pen_v[ei] + cross(s.pen_w[ei], ra)
        ddep = -((va - vp) * da).sum(-1)
        fn = np.maximum(tac.contact_stiffness * dep + tac.contact_damping * ddep, 0.0)
        fa = fn[:, None] * da  # force of the pen on each taxel (outward along da)
        sensor_in = np.zeros((E, 3 * T))
        sensor_in[ei, ki] = np.maximum(-(fa * na).sum(-1), 0.0)
        sensor_in = sensor_in.reshape(E, 3, T)
        cols = np.arange(n)
        S_env = np.zeros((E, n))
        S_env[ei, cols] = 1.0
        S_pad = np.zeros((3 * E, n))
        S_pad[ei * 3 + fi, cols] = 1.0

        # Pen wrench accumulators and implicit matrices.
        force = -(S_env @ fa) + np.array([0.0, 0.0, -GRAVITY]) * p.mass[:, None]
        torque = -(S_env @ cross(ra, fa))
        wg = np.concatenate([da, cross(ra, da)], axis=-1)
        outer = (wg[:, :, None] * wg[:, None, :]).reshape(n, 36)
        Kg = tac.contact_stiffness * (S_env @ outer).reshape(E, 6, 6)
        Dg = tac.contact_damping * (S_env @ outer).reshape(E, 6, 6)

        # Pad friction anchors (one per pad at the force-weighted taxel centroid).
        fvec = (S_pad @ fa).reshape(E, 3, 3)  # normal force of the pen on each pad
        pad_moment = (S_pad @ cross(xa, fa)).reshape(E, 3, 3)
        nmag = np.linalg.norm(fvec, axis=-1)
        nhat = fvec / np.maximum(nmag, 1e-12)[..., None]
        wsum = np.maximum((S_pad @ fn).reshape(E, 3), 1e-12)
        centroid = (S_pad @ (fn[:, None] * xa)).reshape(E, 3, 3) / wsum[..., None]
        anc = s.fingers
        touching = nmag > 0
        start = touching & ~anc.active
        Rp = pose.pad_rot
        anc.pen_local = np.where(start[..., None], np.einsum("eji,efj->efi", s.pen_R, centroid - s.pen_c[:, None]), anc.pen_local)
        anc.other_local = np.where(start[..., None], np.einsum("efji,efj->efi", Rp, centroid - pose.pad_centre), anc.other_local)
        anc.active = touching
        pa = s.pen_c[:, None] + np.einsum("eij,efj->efi", s.pen_R, anc.pen_local)
        pf = pose.pad_centre + np.einsum("efij,efj->efi", Rp, anc.other_local)
        sep = pf - pa
        sn = (sep * nhat).sum(-1, keepdims=True)
        st = sep - sn * nhat
        kt = cfg.friction_stiffness
        ft = kt * st
        va = s.pen_v[:, None] + cross(s.pen_w[:, None], pa - s.pen_c[:, None])
        vf = point_velocity(pose, s.qd, wrist_vel, pf[:, :, None, :])[:, :, 0]
        vrel = vf - va
        vrel_t = vrel - (vrel * nhat).sum(-1, keepdims=True) * nhat
        ft = ft + cfg.friction_damping * vrel_t
        ftm = np.linalg.norm(ft, axis=-1)
        slip = ftm > p.mu_static[:, None] * nmag
        limit = p.mu_sliding[:, None] * nmag
        ft = np.where(slip[..., None], ft / np.maximum(ftm, 1e-12)[..., None] * limit[..., None], ft)
        st_new = np.where(slip[..., None], ft / kt, st)
        pa_new = pf - st_new - sn * nhat
        anc.pen_local = np.where(slip[..., None], np.einsum("eji,efj->efi", s.pen_R, pa_new - s.pen_c[:, None]), anc.pen_local)
        ft = np.where(anc.active[..., None], ft, 0.0)
        ra = pa - s.pen_c[:, None]
        force = force + ft.sum(1)
        torque = torque + cross(ra, ft).sum(1)
        stuck = (anc.active & ~slip).astype(float)
        proj = np.eye(3) - nhat[..., :, None] * nhat[..., None, :]
        Kg = Kg + _generalise(ra, (kt * stuck)[..., None, None] * proj)
        Dg = Dg + _generalise(ra, (cfg.friction_damping * stuck)[..., None, None] * proj)

        # Pen tip on the paper.
        z = np.array([0.0, 0.0, 1.0])
        tip_c = s.pen_c + (half - cfg.tip_radius) * axis
        tip_pt = tip_c - cfg.tip_radius * z
        rt = tip_pt - s.pen_c
        vtip = s.pen_v + cross(s.pen_w, rt)
        pen_d = cfg.plane_height - tip_pt[:, 2]
        ton = pen_d > 0
        ftip_n = np.where(ton, np.maximum(cfg.plane_stiffness * pen_d - cfg.plane_damping * vtip[:, 2], 0.0), 0.0)
        tanc = s.tip
        tstart = (ftip_n > 0) & ~tanc.active
        tanc.pen_local = np.where(tstart[:, None], np.einsum("eji,ej->ei", s.pen_R, rt), tanc.pen_local)
        tanc.other_local = np.where(tstart[:, None], tip_pt, tanc.other_local)
        tanc.active = ftip_n > 0
        tpa = s.pen_c + np.einsum("eij,ej->ei", s.pen_R, tanc.pen_local)
        tsep = tanc.other_local - tpa
        tsep[:, 2] = 0.0
        tf = kt * tsep - cfg.friction_damping * np.concatenate([vtip[:, :2], np.zeros((E, 1))], -1)
        tfm = np.linalg.norm(tf, axis=-1)
        tslip = tfm > p.mu_tip * ftip_n
        tlim = p.mu_tip * ftip_n
        tf = np.where(tslip[:, None], tf / np.maximum(tfm, 1e-12)[:, None] * tlim[:, None], tf)
        new_world = tpa + tf / kt
        new_world[:, 2] = tanc.other_local[:, 2]
        tanc.other_local = np.where(tslip[:, None], new_world, tanc.other_local)
        tf = np.where(tanc.active[:, None], tf, 0.0)
        ftip = tf + ftip_n[:, None] * z
        force = force + ftip
        torque = torque + cross(rt, ftip)
        kz = np.where(ton, cfg.plane_stiffness, 0.0)[:, None, None, None] * np.outer(z, z)
        ktip = kz + (kt * (tanc.active & ~tslip))[:, None, None, None] * (np.eye(3) - np.outer(z, z))
        Kg = Kg + _generalise(rt[:, None], ktip)
        dz = np.where(ton, cfg.plane_damping, 0.0)[:, None, None, None] * np.outer(z, z)
        Dg = Dg + _generalise(rt[:, None], dz)

        # Linearly implicit Euler for the pen.
        I_t = p.mass * (cfg.pen_length**2 / 12 + p.radius**2 / 4)
        I_a = cfg.axial_inertia_factor * p.mass * p.radius**2 / 2
        Ib = np.zeros((E, 3, 3))
        Ib[:, 0, 0] = I_t
        Ib[:, 1, 1] = I_t
        Ib[:, 2, 2] = I_a
        Iw = s.pen_R @ Ib @ s.pen_R.transpose(0, 2, 1)
        M = np.zeros((E, 6, 6))
        M[:, 0, 0] = M[:, 1, 1] = M[:, 2, 2] = p.mass
        M[:, 3:, 3:] = Iw
        u = np.concatenate([s.pen_v, s.pen_w], -1)
        wrench = np.concatenate([force, torque - cross(s.pen_w, (Iw @ s.pen_w[..., None])[..., 0])], -1)
        A = M + dt * Dg + dt * dt * Kg
        rhs = dt * (wrench - dt * (Kg @ u[..., None])[..., 0])
        du = np.linalg.solve(A, rhs[..., None])[..., 0]
        unew = u + du
        # Finger joints: PD implicit, contact torque explicit.
        tau = joint_torques(pose, fvec - ft, pad_moment - cross(pf, ft))
        qn, qdn = pd_joint_step(s.q, s.qd, s.q_target, self.kp, self.kd, self.hand.joint_inertia, dt, tau)
        lo, hi = self.hand.lower, self.hand.upper
        at_lim = (qn < lo) | (qn > hi)
        qn = np.clip(qn, lo, hi)
        qdn = np.where(at_lim, 0.0, qdn)
        readings = self.sensors.step(sensor_in)
        # Commit.
        s.pen_v, s.pen_w = unew[:, :3], unew[:, 3:]
        s.pen_c = s.pen_c + dt * s.pen_v
        s.pen_R = _orthonormalise(_rodrigues(dt * s.pen_w) @ s.pen_R)
        s.qdd = (qdn - s.qd) / dt
        s.q, s.qd = qn, qdn
        s.wrist = s.wrist + dt * wrist_vel
        s.time = s.time + dt
        self.readings = readings
        self.truth = GroundTruth(
            pen_axis=s.pen_R[:, :, 2].copy(), tip=tip_pt, tip_force=ftip_n, pen_centre=s.pen_c.copy(),
            finger_force=-fvec + ft, finger_normal=nmag, finger_point=centroid,
        )
