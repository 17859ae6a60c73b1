"""Newton backend of the writing simulator: the hand, the pen and the paper as Newton rigid bodies.

:class:`NewtonWritingSim` implements the interface of :class:`sim.WritingSim` (``reset``,
``set_targets``, ``set_wrist_velocity``, ``advance``, ``ground_truth``, ``pose``,
``taxel_world``, ``readings``, ``params``, ``state``), so the environment, PPO and the ablation
run on either backend (``WritingEnvConfig.backend``).

The scene (one per environment) is built with :class:`newton.ModelBuilder` and stepped with
:class:`newton.solvers.SolverMuJoCo` on MuJoCo's C backend (``use_mujoco_cpu=True``):

* **wrist**: a palm body on a D6 joint with three linear axes, PD-driven (``target_ke``,
  ``target_kd``) along a position ramp integrated from the commanded velocity, so it is
  velocity-commanded like the NumPy simulator's kinematic wrist;
* **fingers**: F0, F1, F2 each a proximal and a distal link on revolute MPP and DIP joints about
  ``w = ẑ × u`` with the Table C2 gains as ``target_ke``/``target_kd``, the joint inertia as
  ``armature`` and the joint limits as MuJoCo joint ranges; hand links are gravity-compensated
  (MuJoCo ``gravcomp``), as a position-controlled hand is;
* **pads**: one sphere per distal link whose surface is the envelope of the taxel tops (pad
  radius + taxel radius), colliding only with the pen body;
* **pen**: a free body with a capsule (the part the pads can touch; the last ``cone_length`` is
  excluded) and a small tip sphere colliding only with the paper; mass and inertia per
  environment;
* **paper**: a plane at ``plane_height``.

Friction is MuJoCo's (elliptic cones, condim 3): one Coulomb coefficient per contact, the larger
of the two geoms'. The pads carry the randomised *static* coefficient and the tip sphere the
pen-tip coefficient; the pen and the paper carry 0. MuJoCo has no separate sliding coefficient,
so ``mu_sliding`` is sampled (same random stream as the NumPy backend) but not used.

All environments live side by side in one Newton world (MuJoCo's CPU backend simulates a
single world), ``scene_spacing`` apart, filtered by MuJoCo contype/conaffinity bits so pads
touch only pens and tips touch only the paper.

**Tactile readings from the simulator's contacts.** After each physics step the contact forces
are exported through Newton's ``CONTACT_F`` solver observable. Each pad's normal force (the sum
over its contacts with the pen) is shared among the taxels whose hemispheres lie within
``skin_depth`` of the pen surface (the sensor skin), in proportion to that overlap; taxels in
the gaps between hemispheres get nothing. The normal component drives each taxel's
mass–spring–damper (:class:`tactile.TaxelSensors`), so the readings carry the simulator's forces
and the pads' geometric pattern, dead zones included.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from typing import Literal

import numpy as np

from softact.config import require
from softact.rigid.writing.hand import HandConfig, HandPose, finger_axes, forward_kinematics
from softact.rigid.writing.sim import GRAVITY, GroundTruth, PenParams, RandomisationConfig, SimConfig, initial_configuration
from softact.rigid.writing.tactile import TactileConfig, TaxelSensors, capsule_penetration, taxel_layout

log = logging.getLogger(__name__)

# Newton collision groups: pads and pen bodies share group 1, tips and the paper group 2; the
# pads of one hand are filtered pairwise (their spheres overlap near the pen).
_PAD_GROUP = _PEN_GROUP = 1
_TIP_GROUP = _PAPER_GROUP = 2
_ROLE_PAD0, _ROLE_CAPSULE, _ROLE_TIP, _ROLE_PAPER = 0, 3, 4, 5
_PARAM_FIELDS = ("mass", "radius", "grasp_offset", "tip_height", "mu_static", "mu_sliding", "mu_tip")
_TRUTH_FIELDS = ("pen_axis", "tip", "tip_force", "pen_centre", "finger_force", "finger_normal", "finger_point")


@dataclass(kw_only=True, frozen=True)
class NewtonSimConfig:
    """Settings of the Newton/MuJoCo backend (the physics shared with the NumPy backend is :class:`sim.SimConfig`)."""

    dt: float = 0.005
    """Physics step of this backend, s (replaces ``SimConfig.dt``, the NumPy backend's 2 ms: MuJoCo's
    implicit-in-velocity integrator is stable at 5 ms, and the per-step cost is mostly fixed overhead)."""
    squeeze: float = 0.0002
    """Inward pad travel commanded beyond the initial grasp, m (replaces ``SimConfig.squeeze``: MuJoCo's
    contacts are stiffer than the NumPy taxel penalties, so 0.2 mm gives the NumPy backend's ~2 N grip)."""
    pad_solref: tuple[float, float] = (0.01, 1.0)
    """MuJoCo ``solref`` (time constant s, damping ratio) of the pad–pen contacts (2·dt: as stiff as is stable)."""
    tip_solref: tuple[float, float] = (0.02, 1.0)
    """MuJoCo ``solref`` of the pen tip on the paper. (20 ms, 1) gives a paper stiffness of about
    3.1 kN/m (measured: tip force against tip depth), the NumPy backend's 3 kN/m, for which the
    compliant wrist's 20 Hz admittance loop was tuned; at 12 ms it was ~8.9 kN/m and the hold
    policy's tip force averaged 1.28 N against the 0.5 N target."""
    solimp: tuple[float, float, float, float, float] = (0.95, 0.99, 0.0002, 0.5, 2.0)
    """MuJoCo ``solimp`` of all contacts (d0, d_width, width m, midpoint, power): the impedance reaches
    0.99 within 0.2 mm of penetration (MuJoCo's default width of 1 mm is metre-scale)."""
    iterations: int = 20
    """MuJoCo constraint-solver iterations per step."""
    ls_iterations: int = 10
    """MuJoCo line-search iterations."""
    cone: Literal["elliptic", "pyramidal"] = "elliptic"
    """Friction cone."""
    impratio: float = 1.0
    """MuJoCo's frictional-to-normal impedance ratio (10 made grips erratic in a probe; the no-slip
    iterations below remove the creep instead)."""
    noslip_iterations: int = 10
    """MuJoCo's no-slip post-solver iterations. Without them MuJoCo's soft friction lets a held pen
    creep down through the grasp at 2–3 mm/s; with 10 the creep is below 0.01 mm/s."""
    contact_gap: float = 0.0005
    """Newton shape ``gap`` (MuJoCo contact margin), m: contacts are generated this far before touching
    (Newton's metre-scale default of 0.1 m would create contacts between every nearby pair)."""
    skin_depth: float = 0.0003
    """Depth of the sensor skin, m: taxels within this distance of the pen surface share the pad's contact force."""
    wrist_mass: float = 0.5
    """Palm mass, kg."""
    wrist_stiffness: float = 20000.0
    """PD stiffness of the wrist's linear axes, N/m."""
    wrist_damping: float = 300.0
    """PD damping of the wrist's linear axes, N·s/m."""
    proximal_mass: float = 0.005
    """Proximal link mass, kg (small: the joint inertia sits in the armature)."""
    distal_mass: float = 0.003
    """Distal link mass, kg."""
    scene_spacing: float = 0.3
    """Distance between neighbouring environments in the shared world, m."""
    contacts_per_scene: int = 16
    """Contact capacity per environment (MuJoCo ``nconmax`` / exported contacts); a scene normally
    has 3–4 (Newton's automatic estimate, 4, overflowed when a pad touched the pen twice)."""
    scratch_resets: int = 3
    """Resets of at most this many environments (and not all) settle in a one-scene scratch
    simulator instead of stepping the whole batch (0 = never)."""

    def __post_init__(self) -> None:
        require(self.dt > 0, "dt", f"must be > 0 s, got {self.dt}")
        require(self.squeeze >= 0, "squeeze", f"must be >= 0 m, got {self.squeeze}")
        for n in ("pad_solref", "tip_solref"):
            tc, dr = getattr(self, n)
            require(tc >= 2 * self.dt and dr > 0, n, f"time constant must be >= 2*dt ({2 * self.dt} s) and damping ratio > 0, got {getattr(self, n)}")
        require(len(self.solimp) == 5 and 0 < self.solimp[0] <= self.solimp[1] < 1 and self.solimp[2] > 0, "solimp",
                f"must be (d0, d_width, width, midpoint, power) with 0 < d0 <= d_width < 1 and width > 0 m, got {self.solimp}")
        require(self.iterations >= 1 and self.ls_iterations >= 1, "iterations", "iterations and ls_iterations must be >= 1")
        require(self.cone in ("elliptic", "pyramidal"), "cone", f"must be 'elliptic' or 'pyramidal', got {self.cone!r}")
        require(self.skin_depth > 0, "skin_depth", f"must be > 0 m, got {self.skin_depth}")
        for n in ("wrist_mass", "wrist_stiffness", "wrist_damping", "proximal_mass", "distal_mass"):
            require(getattr(self, n) > 0, n, f"must be > 0, got {getattr(self, n)}")
        require(self.contacts_per_scene >= 4, "contacts_per_scene", f"must be >= 4, got {self.contacts_per_scene}")
        require(self.scratch_resets >= 0, "scratch_resets", f"must be >= 0, got {self.scratch_resets}")
        require(self.scene_spacing >= 0.2, "scene_spacing", f"must be >= 0.2 m (a hand spans ~0.1 m), got {self.scene_spacing}")


@dataclass
class NewtonSimState:
    """Snapshot of the simulator state in the NumPy backend's layout (read-only copies, refreshed every step).

    Attributes:
        wrist, wrist_vel: ``(E, 3)`` m, m/s (commanded velocity). q, qd, qdd: ``(E, 3, 2)`` joint
        angles rad, rates rad/s, accelerations over the last physics step rad/s². q_target:
        ``(E, 3, 2)`` rad. pen_c: ``(E, 3)`` m. pen_R: ``(E, 3, 3)`` (column 2 = pen axis).
        pen_v, pen_w: ``(E, 3)`` m/s, rad/s. time: ``(E,)`` s.
    """

    wrist: np.ndarray
    wrist_vel: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    q_target: np.ndarray
    pen_c: np.ndarray
    pen_R: np.ndarray
    pen_v: np.ndarray
    pen_w: np.ndarray
    time: np.ndarray


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)`` in Warp's ``(x, y, z, w)`` order."""
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


class NewtonWritingSim:
    """Batched writing scenes simulated by Newton with SolverMuJoCo (MuJoCo CPU backend).

    Args:
        num_envs: Batch size ``E``.
        hand: Hand geometry and joint dynamics. tactile: Pads and taxel sensors.
        sim: Physics parameters shared with the NumPy backend (``dt``, pen and paper geometry,
            grasp set-up, settle time; the penalty and anchor stiffnesses are NumPy-only).
        randomisation: Domain randomisation ranges.
        newton_cfg: Backend settings.

    Raises:
        ImportError: Newton's MuJoCo backend (``mujoco``, ``mujoco-warp``) is not installed.
    """

    def __init__(self, num_envs: int, hand: HandConfig, tactile: TactileConfig, sim: SimConfig, randomisation: RandomisationConfig,
                 newton_cfg: NewtonSimConfig | None = None) -> None:
        require(num_envs >= 1, "num_envs", f"must be >= 1, got {num_envs}")
        import warp as wp

        # Warp logs its banner and module loads to stdout at INFO level; keep ``--json`` output clean.
        wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
        wp.init()
        import newton

        self._wp, self._newton = wp, newton
        self.E = num_envs
        self.ncfg = newton_cfg or NewtonSimConfig()
        # This backend's own step and squeeze replace the NumPy backend's (see NewtonSimConfig).
        self.hand, self.tac, self.dr = hand, tactile, randomisation
        self.cfg = dataclasses.replace(sim, dt=self.ncfg.dt, squeeze=self.ncfg.squeeze, settle_time=max(sim.settle_time, self.ncfg.dt))
        self.taxel_local, self.taxel_normal_local = taxel_layout(tactile)
        self.kp = np.asarray(hand.kp, float).reshape(3, 2)
        self.kd = np.asarray(hand.kd, float).reshape(3, 2)
        self.params = PenParams.sample(np.random.default_rng(0), num_envs, randomisation)
        self.sensors = TaxelSensors(tactile, (num_envs, 3, tactile.num_taxels), self.cfg.dt)
        self.readings = np.zeros((num_envs, 3, tactile.num_taxels))
        col = np.arange(num_envs)
        self.origins = np.stack([(col % 4) * self.ncfg.scene_spacing, (col // 4) * self.ncfg.scene_spacing, np.zeros(num_envs)], -1)
        self._build()
        self._wrist_target = np.zeros((num_envs, 3))
        self._wrist_vel = np.zeros((num_envs, 3))
        self._q_target = np.zeros((num_envs, 3, 2))
        self._qdd = np.zeros((num_envs, 3, 2))
        self._time = np.zeros(num_envs)
        self.truth: GroundTruth | None = None
        self._scratch: NewtonWritingSim | None = None
        self._newton.eval_fk(self.model, self._s0.joint_q, self._s0.joint_qd, self._s0)
        self._last_contacts = self._read_contacts()
        self._refresh(self._last_contacts)

    # ----------------------------------------------------------------- build
    def _build(self) -> None:
        wp, newton = self._wp, self._newton
        from newton.solvers import SolverMuJoCo

        hand, tac, cfg, nc = self.hand, self.tac, self.cfg, self.ncfg
        b = newton.ModelBuilder(up_axis=newton.Axis.Z, gravity=(0.0, 0.0, -GRAVITY))
        SolverMuJoCo.register_custom_attributes(b)
        u, w = finger_axes()
        E = self.E
        q0, _, wrist0, pen_c0 = initial_configuration(hand, tac, cfg, self.params)
        tiny = wp.mat33(np.eye(3) * 1e-7)

        def attrs(solref: tuple[float, float]) -> dict[str, object]:
            return {"mujoco:geom_solimp": wp.types.vector(5, wp.float32)(*nc.solimp)}

        def shape_cfg(mu: float, group: int, solref: tuple[float, float]) -> object:
            # Newton maps a shape's (ke, kd) to MuJoCo's solref as timeconst = 2/kd, dampratio = kd/(2 sqrt(ke)).
            kd = 2.0 / solref[0]
            ke = (kd / (2.0 * solref[1])) ** 2
            return newton.ModelBuilder.ShapeConfig(mu=mu, density=0.0, collision_group=group, gap=nc.contact_gap, ke=ke, kd=kd)

        self._finger_joint = np.zeros((E, 3, 2), int)
        self._wrist_joint = np.zeros(E, int)
        self._pen_body = np.zeros(E, int)
        self._pad_shape = np.zeros((E, 3), int)
        self._capsule_shape = np.zeros(E, int)
        self._tip_shape = np.zeros(E, int)
        half = cfg.pen_length / 2
        for e in range(E):
            o = self.origins[e]
            palm = b.add_link(xform=wp.transform(tuple(o + wrist0[e]), wp.quat_identity()), mass=nc.wrist_mass, inertia=wp.mat33(np.eye(3) * 1e-5),
                              custom_attributes={"mujoco:gravcomp": 1.0})
            lin = [newton.ModelBuilder.JointDofConfig(axis=a, target_ke=nc.wrist_stiffness, target_kd=nc.wrist_damping)
                   for a in (newton.Axis.X, newton.Axis.Y, newton.Axis.Z)]
            jw = b.add_joint_d6(-1, palm, linear_axes=lin, parent_xform=wp.transform(tuple(o), wp.quat_identity()))
            self._wrist_joint[e] = jw
            joints = [jw]
            for i in range(3):
                base = hand.base_radius * u[i]
                top = o + wrist0[e] + base
                prox = b.add_link(xform=wp.transform(tuple(top), wp.quat_identity()), mass=nc.proximal_mass, com=wp.vec3(0.0, 0.0, -hand.proximal_length / 2),
                                  inertia=tiny, custom_attributes={"mujoco:gravcomp": 1.0})
                j1 = b.add_joint_revolute(palm, prox, parent_xform=wp.transform(tuple(base), wp.quat_identity()), axis=tuple(w[i]),
                                          target_ke=hand.kp[2 * i], target_kd=hand.kd[2 * i], armature=hand.joint_inertia,
                                          limit_lower=hand.q_lower[0], limit_upper=hand.q_upper[0])
                dist = b.add_link(xform=wp.transform(tuple(top - [0.0, 0.0, hand.proximal_length]), wp.quat_identity()), mass=nc.distal_mass,
                                  com=wp.vec3(0.0, 0.0, -hand.distal_length / 2), inertia=tiny, custom_attributes={"mujoco:gravcomp": 1.0})
                j2 = b.add_joint_revolute(prox, dist, parent_xform=wp.transform((0.0, 0.0, -hand.proximal_length), wp.quat_identity()), axis=tuple(w[i]),
                                          target_ke=hand.kp[2 * i + 1], target_kd=hand.kd[2 * i + 1], armature=hand.joint_inertia,
                                          limit_lower=hand.q_lower[1], limit_upper=hand.q_upper[1])
                # Pad sphere centre in the distal frame at q = 0: E − t·u... see hand.py (n(0) = −u).
                c = np.array([0.0, 0.0, -hand.distal_length]) + (tac.pad_radius - hand.pad_thickness) * u[i]
                self._pad_shape[e, i] = b.add_shape_sphere(dist, xform=wp.transform(tuple(c), wp.quat_identity()), radius=tac.pad_radius + tac.taxel_radius,
                                                           cfg=shape_cfg(float(self.params.mu_static[e]), _PAD_GROUP, nc.pad_solref), custom_attributes=attrs(nc.pad_solref))
                self._finger_joint[e, i] = (j1, j2)
                joints += [j1, j2]
            b.add_articulation(joints)
            for i in range(3):
                b.add_shape_collision_filter_pair(int(self._pad_shape[e, i]), int(self._pad_shape[e, (i + 1) % 3]))
            m, r = float(self.params.mass[e]), float(self.params.radius[e])
            pen = b.add_body(xform=wp.transform(tuple(o + pen_c0[e]), wp.quat(1.0, 0.0, 0.0, 0.0)), mass=m, inertia=wp.mat33(np.diag(self._pen_inertia(m, r))))
            self._pen_body[e] = pen
            self._capsule_shape[e] = b.add_shape_capsule(pen, xform=wp.transform((0.0, 0.0, -cfg.cone_length / 2), wp.quat_identity()), radius=r,
                                                         half_height=half - cfg.cone_length / 2, cfg=shape_cfg(1e-4, _PEN_GROUP, nc.pad_solref), custom_attributes=attrs(nc.pad_solref))
            self._tip_shape[e] = b.add_shape_sphere(pen, xform=wp.transform((0.0, 0.0, half - cfg.tip_radius), wp.quat_identity()), radius=cfg.tip_radius,
                                                    cfg=shape_cfg(float(self.params.mu_tip[e]), _TIP_GROUP, nc.tip_solref), custom_attributes=attrs(nc.tip_solref))
        self._paper_shape = b.add_shape_plane(xform=wp.transform((0.0, 0.0, cfg.plane_height), wp.quat_identity()), width=0.0, length=0.0,
                                              cfg=shape_cfg(1e-4, _PAPER_GROUP, nc.tip_solref), custom_attributes=attrs(nc.tip_solref))
        self.model = b.finalize(device="cpu")
        self.solver = SolverMuJoCo(self.model, use_mujoco_cpu=True, solver="newton", integrator="implicitfast", cone=nc.cone,
                                   iterations=nc.iterations, ls_iterations=nc.ls_iterations, impratio=nc.impratio,
                                   nconmax=nc.contacts_per_scene * E)
        self.solver.mj_model.opt.noslip_iterations = nc.noslip_iterations
        mdl = self.model
        qs, qds, ts = mdl.joint_q_start.numpy(), mdl.joint_qd_start.numpy(), mdl.joint_target_q_start.numpy()
        self._iq = qs[self._finger_joint]            # (E, 3, 2) coordinate of each finger joint
        self._iqd = qds[self._finger_joint]
        self._it = ts[self._finger_joint]
        self._iw = qs[self._wrist_joint][:, None] + np.arange(3)
        self._iwd = qds[self._wrist_joint][:, None] + np.arange(3)
        self._itw = ts[self._wrist_joint][:, None] + np.arange(3)
        pen_joint = np.array([int(np.flatnonzero(mdl.joint_child.numpy() == p)[0]) for p in self._pen_body])
        self._ipen = qs[pen_joint][:, None] + np.arange(7)
        self._ipend = qds[pen_joint][:, None] + np.arange(6)
        # Shape id -> (environment, role) for the contact export.
        n_shape = mdl.shape_count
        self._shape_env = np.full(n_shape, -1)
        self._shape_role = np.full(n_shape, -1)
        for e in range(E):
            for i in range(3):
                self._shape_env[self._pad_shape[e, i]], self._shape_role[self._pad_shape[e, i]] = e, _ROLE_PAD0 + i
            self._shape_env[self._capsule_shape[e]], self._shape_role[self._capsule_shape[e]] = e, _ROLE_CAPSULE
            self._shape_env[self._tip_shape[e]], self._shape_role[self._tip_shape[e]] = e, _ROLE_TIP
        self._shape_role[self._paper_shape] = _ROLE_PAPER
        m2n = self.solver.mjc_geom_to_newton_shape.numpy()[0]
        self._geom = np.full(n_shape, -1)
        self._geom[m2n[m2n >= 0]] = np.flatnonzero(m2n >= 0)
        b2n = self.solver.mjc_body_to_newton.numpy()[0]
        self._mj_body = np.full(mdl.body_count, -1)
        self._mj_body[b2n[b2n >= 0]] = np.flatnonzero(b2n >= 0)
        self._s0, self._s1 = mdl.state(), mdl.state()
        self._control = mdl.control()
        self._pipeline = newton.CollisionPipeline(mdl, rigid_contact_max=self.solver.get_max_contact_count(), soft_contact_max=0)
        self._contacts = self._pipeline.contacts()
        self._obs = self.solver.observables({self.solver.ObservableKind.CONTACT_F}, contacts=self._contacts)
        self._target_q = self._control.joint_target_q.numpy().copy()
        self._target_qd = self._control.joint_target_qd.numpy().copy()
        log.info("Newton writing scene: %d envs, %d bodies, %d shapes, %d dofs, MuJoCo %d geoms", E, mdl.body_count, n_shape, mdl.joint_dof_count, self.solver.mj_model.ngeom)

    def _pen_inertia(self, m: float, r: float) -> tuple[float, float, float]:
        L = self.cfg.pen_length
        it = m * (L * L / 12 + r * r / 4)
        return it, it, m * r * r / 2

    # ----------------------------------------------------------------- reset
    def _apply_params(self, idx: np.ndarray) -> None:
        """Write the randomised pen mass, inertia, radius and friction of environments ``idx`` into the model."""
        mdl, p = self.model, self.params
        mass, inv_mass = mdl.body_mass.numpy(), mdl.body_inv_mass.numpy()
        inertia, inv_inertia = mdl.body_inertia.numpy(), mdl.body_inv_inertia.numpy()
        scale, mu = mdl.shape_scale.numpy(), mdl.shape_material_mu.numpy()
        for e in idx:
            bdy = self._pen_body[e]
            diag = np.array(self._pen_inertia(float(p.mass[e]), float(p.radius[e])))
            mass[bdy], inv_mass[bdy] = p.mass[e], 1.0 / p.mass[e]
            inertia[bdy], inv_inertia[bdy] = np.diag(diag), np.diag(1.0 / diag)
            scale[self._capsule_shape[e], 0] = p.radius[e]
            mu[self._pad_shape[e]] = p.mu_static[e]
            mu[self._tip_shape[e]] = p.mu_tip[e]
        mdl.body_mass.assign(mass)
        mdl.body_inv_mass.assign(inv_mass)
        mdl.body_inertia.assign(inertia)
        mdl.body_inv_inertia.assign(inv_inertia)
        mdl.shape_scale.assign(scale)
        mdl.shape_material_mu.assign(mu)
        flags = self._newton.ModelFlags
        self.solver.notify_model_changed(flags.BODY_INERTIAL_PROPERTIES | flags.SHAPE_PROPERTIES)
        # Newton 1.8 pushes changed shape properties only into the MuJoCo Warp model; on the C
        # backend the compiled mjModel keeps its geoms, so radius and friction go there directly.
        mj = self.solver.mj_model
        for e in idx:
            g = self._geom[self._capsule_shape[e]]
            mj.geom_size[g, 0] = p.radius[e]
            mj.geom_rbound[g] = mj.geom_size[g, 1] + p.radius[e]
            mj.geom_friction[self._geom[self._pad_shape[e]], 0] = p.mu_static[e]
            mj.geom_friction[self._geom[self._tip_shape[e]], 0] = p.mu_tip[e]
        for e in idx:
            bdy = self._mj_body[self._pen_body[e]]
            if abs(mj.body_mass[bdy] - p.mass[e]) > 1e-6 * p.mass[e]:
                raise RuntimeError(f"pen mass of environment {e} did not reach MuJoCo ({mj.body_mass[bdy]} kg, expected {p.mass[e]} kg)")

    def reset(self, rng: np.random.Generator, mask: np.ndarray | None = None) -> None:
        """Re-draw parameters and reset the environments where ``mask`` (``(E,)`` bool) is true, then settle.

        All environments share one MuJoCo model. When at most ``scratch_resets`` of them (and not
        all) are reset, each is settled (``settle_time``, wrist still, fingers at their squeeze
        targets) in a one-scene scratch simulator and its settled state copied in, so the others
        are not advanced and the cost does not grow with the batch. Otherwise the whole batch
        steps through the settle phase, with the other environments saved and restored around it.
        """
        mask = np.ones(self.E, bool) if mask is None else np.asarray(mask, bool)
        idx = np.flatnonzero(mask)
        if idx.size == 0:
            return
        fresh = PenParams.sample(rng, idx.size, self.dr)
        if idx.size <= self.ncfg.scratch_resets and idx.size < self.E:
            self._reset_via_scratch(idx, fresh)
        else:
            self._reset_in_place(mask, fresh)

    def _reset_via_scratch(self, idx: np.ndarray, fresh: PenParams) -> None:
        if self._scratch is None:
            self._scratch = NewtonWritingSim(1, self.hand, self.tac, self.cfg, self.dr, dataclasses.replace(self.ncfg, scratch_resets=0))
        sc = self._scratch
        for f in _PARAM_FIELDS:
            getattr(self.params, f)[idx] = getattr(fresh, f)
        self._apply_params(idx)
        jq, jqd = self._s0.joint_q.numpy(), self._s0.joint_qd.numpy()
        assert self.truth is not None
        truth = {f: getattr(self.truth, f).copy() for f in _TRUTH_FIELDS}
        for j, e in enumerate(idx):
            sc._reset_in_place(np.ones(1, bool), PenParams(**{f: getattr(fresh, f)[j:j + 1].copy() for f in _PARAM_FIELDS}))
            sjq, sjqd = sc._s0.joint_q.numpy(), sc._s0.joint_qd.numpy()
            jq[self._iq[e]], jq[self._iw[e]] = sjq[sc._iq[0]], sjq[sc._iw[0]]
            jq[self._ipen[e]] = sjq[sc._ipen[0]] + np.concatenate([self.origins[e] - sc.origins[0], np.zeros(4)])
            jqd[self._iqd[e]], jqd[self._iwd[e]], jqd[self._ipend[e]] = sjqd[sc._iqd[0]], sjqd[sc._iwd[0]], sjqd[sc._ipend[0]]
            self.sensors.state[e], self.readings[e] = sc.sensors.state[0], sc.readings[0]
            self._wrist_target[e], self._q_target[e], self._qdd[e] = sc._wrist_target[0], sc._q_target[0], sc._qdd[0]
            self._wrist_vel[e], self._time[e] = 0.0, 0.0
            for f in _TRUTH_FIELDS:
                truth[f][e] = getattr(sc.truth, f)[0]
        self._s0.joint_q.assign(jq)
        self._s0.joint_qd.assign(jqd)
        self._newton.eval_fk(self.model, self._s0.joint_q, self._s0.joint_qd, self._s0)
        self._refresh(self._last_contacts)
        self.truth = GroundTruth(**truth)

    def _reset_in_place(self, mask: np.ndarray, fresh: PenParams) -> None:
        idx = np.flatnonzero(mask)
        for f in _PARAM_FIELDS:
            getattr(self.params, f)[idx] = getattr(fresh, f)
        self._apply_params(idx)
        q0, qt, wrist0, pen_c0 = initial_configuration(self.hand, self.tac, self.cfg, fresh)
        keep = np.flatnonzero(~mask)
        jq, jqd = self._s0.joint_q.numpy(), self._s0.joint_qd.numpy()
        saved = (jq.copy(), jqd.copy(), self._wrist_target.copy(), self._wrist_vel.copy(), self._q_target.copy(), self.sensors.state.copy(),
                 self.readings.copy(), self._time.copy(), self._qdd.copy())
        jq[self._iq[idx]] = q0
        jqd[self._iqd[idx]] = 0.0
        jq[self._iw[idx]] = wrist0
        jqd[self._iwd[idx]] = 0.0
        jq[self._ipen[idx]] = np.concatenate([self.origins[idx] + pen_c0, np.tile([1.0, 0.0, 0.0, 0.0], (idx.size, 1))], -1)
        jqd[self._ipend[idx]] = 0.0
        self._s0.joint_q.assign(jq)
        self._s0.joint_qd.assign(jqd)
        self._wrist_target[idx] = wrist0
        self._wrist_vel[:] = 0.0
        self._q_target[idx] = qt
        self.sensors.reset(mask)
        self._time[idx] = 0.0
        self._run(int(round(self.cfg.settle_time / self.cfg.dt)))
        if keep.size:
            jq_s, jqd_s = saved[0], saved[1]
            jq, jqd = self._s0.joint_q.numpy(), self._s0.joint_qd.numpy()
            for arr_idx in (self._iq, self._iw, self._ipen):
                jq[arr_idx[keep]] = jq_s[arr_idx[keep]]
            for arr_idx in (self._iqd, self._iwd, self._ipend):
                jqd[arr_idx[keep]] = jqd_s[arr_idx[keep]]
            self._s0.joint_q.assign(jq)
            self._s0.joint_qd.assign(jqd)
            self._wrist_target[keep] = saved[2][keep]
            self._q_target[keep] = saved[4][keep]
            self.sensors.state[keep] = saved[5][keep]
            self.readings[keep] = saved[6][keep]
            self._time[keep] = saved[7][keep]
            self._qdd[keep] = saved[8][keep]
            # Bodies of the restored environments: recompute from their joints for the truth below.
            self._newton.eval_fk(self.model, self._s0.joint_q, self._s0.joint_qd, self._s0)
        self._wrist_vel[:] = saved[3]
        self._wrist_vel[idx] = 0.0
        truth_old = self.truth
        self._refresh(self._last_contacts)
        if truth_old is not None and keep.size:
            for f in _TRUTH_FIELDS:
                getattr(self.truth, f)[keep] = getattr(truth_old, f)[keep]

    # ------------------------------------------------------------- commands
    def set_targets(self, q_target: np.ndarray) -> None:
        """Set joint targets ``(E, 3, 2)`` rad (clipped to the joint limits)."""
        self._q_target = np.clip(np.asarray(q_target, float), self.hand.lower, self.hand.upper)
        self.state.q_target = self._q_target.copy()

    def set_wrist_velocity(self, v: np.ndarray) -> None:
        """Set the wrist translation velocity ``(E, 3)`` m/s held until changed."""
        self._wrist_vel = np.asarray(v, float).reshape(self.E, 3).copy()
        self.state.wrist_vel = self._wrist_vel.copy()

    def advance(self, duration: float) -> None:
        """Simulate ``duration`` seconds (rounded to whole physics steps) for every environment."""
        self._run(max(1, int(round(duration / self.cfg.dt))))
        self._refresh(self._last_contacts)

    # -------------------------------------------------------------- physics
    def _run(self, steps: int) -> None:
        dt = self.cfg.dt
        for _ in range(steps):
            self._wrist_target = self._wrist_target + dt * self._wrist_vel
            self._target_q[self._it] = self._q_target
            self._target_q[self._itw] = self._wrist_target
            self._target_qd[self._itw] = self._wrist_vel
            self._control.joint_target_q.assign(self._target_q)
            self._control.joint_target_qd.assign(self._target_qd)
            qd_before = self._s0.joint_qd.numpy()[self._iqd]
            self.solver.step(self._s0, self._s1, self._control, self._contacts, dt, observables=self._obs)
            self._s0, self._s1 = self._s1, self._s0
            self._qdd = (self._s0.joint_qd.numpy()[self._iqd] - qd_before) / dt
            self._time += dt
            self._last_contacts = self._read_contacts()
            self.readings = self.sensors.step(self._taxel_input(self._last_contacts))

    def _read_contacts(self) -> dict[str, np.ndarray]:
        """Per environment: pad normal force ``(E, 3)``, pad force on the pen ``(E, 3, 3)``, contact point ``(E, 3, 3)``, tip force ``(E, 3)``."""
        c = self._contacts
        n = int(c.rigid_contact_count.numpy()[0])
        E = self.E
        out = {"pad_normal": np.zeros((E, 3)), "pad_force": np.zeros((E, 3, 3)), "pad_point": np.zeros((E, 3, 3)), "tip_force": np.zeros((E, 3))}
        if n == 0:
            return out
        s0, s1 = c.rigid_contact_shape0.numpy()[:n], c.rigid_contact_shape1.numpy()[:n]
        f = self._obs.contact_f.numpy()[:n, :3].astype(float)
        nrm = c.rigid_contact_normal.numpy()[:n].astype(float)
        r0, r1 = self._shape_role[s0], self._shape_role[s1]
        # contact_f is the force on shape0's body; flip it to get the force on the pen.
        pen_is_0 = (r0 == _ROLE_CAPSULE) | (r0 == _ROLE_TIP)
        f_pen = np.where(pen_is_0[:, None], f, -f)
        n_pen = np.where(pen_is_0[:, None], nrm, -nrm)  # normal pointing from shape0 to shape1, oriented to push on the pen
        body_q = self._s0.body_q.numpy()
        p0 = c.rigid_contact_point0.numpy()[:n].astype(float)
        b0 = self.model.shape_body.numpy()[s0]
        world_p = np.where((b0 >= 0)[:, None], _transform_points(body_q[np.maximum(b0, 0)], p0), p0)
        pad_role = np.where(r0 < 3, r0, np.where(r1 < 3, r1, -1))
        is_pad = (pad_role >= 0) & ((r0 == _ROLE_CAPSULE) | (r1 == _ROLE_CAPSULE))
        is_tip = ((r0 == _ROLE_TIP) & (r1 == _ROLE_PAPER)) | ((r1 == _ROLE_TIP) & (r0 == _ROLE_PAPER))
        env = np.where(r0 == _ROLE_PAPER, self._shape_env[s1], self._shape_env[s0])
        fn = np.abs((f_pen * n_pen).sum(-1))
        k = np.flatnonzero(is_pad)
        np.add.at(out["pad_normal"], (env[k], pad_role[k]), fn[k])
        np.add.at(out["pad_force"], (env[k], pad_role[k]), f_pen[k])
        np.add.at(out["pad_point"], (env[k], pad_role[k]), fn[k, None] * world_p[k])
        k = np.flatnonzero(is_tip)
        np.add.at(out["tip_force"], env[k], f_pen[k])
        w = out["pad_normal"]
        out["pad_point"] = np.where(w[..., None] > 0, out["pad_point"] / np.maximum(w, 1e-12)[..., None], 0.0)
        return out

    def _pen_segment(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        body_q = self._s0.body_q.numpy()[self._pen_body].astype(float)
        c = body_q[:, :3] - self.origins
        R = _quat_to_matrix(body_q[:, 3:])
        axis = R[:, :, 2]
        half = self.cfg.pen_length / 2
        return c - half * axis, c + (half - self.cfg.cone_length) * axis, c, R

    def _taxel_input(self, contacts: dict[str, np.ndarray]) -> np.ndarray:
        """Normal force on every taxel ``(E, 3, T)`` N: each pad's contact force shared by skin overlap."""
        E, T = self.E, self.tac.num_taxels
        fn_pad = contacts["pad_normal"]
        out = np.zeros((E, 3, T))
        if not (fn_pad > 0).any():
            return out
        pos, nrm = self.taxel_world(self._pose_now())
        seg_a, seg_b, _, _ = self._pen_segment()
        depth, direc = capsule_penetration(pos.reshape(E, 3 * T, 3), seg_a, seg_b, self.params.radius + self.ncfg.skin_depth, self.tac.taxel_radius)
        depth = depth.reshape(E, 3, T)
        push = np.maximum(-(direc.reshape(E, 3, T, 3) * nrm).sum(-1), 0.0)  # normal component of a push along direc
        total = depth.sum(-1, keepdims=True)
        share = np.where(total > 0, depth / np.maximum(total, 1e-15), 0.0)
        return fn_pad[..., None] * share * push

    # -------------------------------------------------------------- queries
    def _pose_now(self) -> HandPose:
        jq = self._s0.joint_q.numpy()
        return forward_kinematics(self.hand, jq[self._iw].astype(float), jq[self._iq].astype(float), self.tac.pad_radius)

    def _refresh(self, contacts: dict[str, np.ndarray]) -> None:
        jq, jqd = self._s0.joint_q.numpy().astype(float), self._s0.joint_qd.numpy().astype(float)
        seg_a, seg_b, c, R = self._pen_segment()
        body_qd = self._s0.body_qd.numpy()[self._pen_body].astype(float)
        self.state = NewtonSimState(
            wrist=jq[self._iw], wrist_vel=self._wrist_vel.copy(), q=jq[self._iq], qd=jqd[self._iqd], qdd=self._qdd.copy(), q_target=self._q_target.copy(),
            pen_c=c, pen_R=R, pen_v=body_qd[:, :3], pen_w=body_qd[:, 3:], time=self._time.copy(),
        )
        axis = R[:, :, 2]
        tip_c = c + (self.cfg.pen_length / 2 - self.cfg.tip_radius) * axis
        self.truth = GroundTruth(
            pen_axis=axis, tip=tip_c - self.cfg.tip_radius * np.array([0.0, 0.0, 1.0]), tip_force=np.maximum(contacts["tip_force"][:, 2], 0.0),
            pen_centre=c, finger_force=contacts["pad_force"], finger_normal=contacts["pad_normal"],
            finger_point=np.where(contacts["pad_normal"][..., None] > 0, contacts["pad_point"] - self.origins[:, None], 0.0),
        )

    def pose(self) -> HandPose:
        """Current forward kinematics of the hand (from the simulated joint coordinates)."""
        return forward_kinematics(self.hand, self.state.wrist, self.state.q, self.tac.pad_radius)

    def taxel_world(self, pose: HandPose | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Taxel centres and normals in the world, each ``(E, 3, T, 3)``."""
        pose = self.pose() if pose is None else pose
        rT = pose.pad_rot.transpose(0, 1, 3, 2)
        return pose.pad_centre[:, :, None, :] + self.taxel_local @ rT, self.taxel_normal_local @ rT

    def ground_truth(self) -> GroundTruth:
        """Truth of the last physics step (pen pose, tip, contact forces from Newton's contact export)."""
        assert self.truth is not None
        return self.truth

    def pen_axis(self) -> np.ndarray:
        """``(E, 3)`` unit pen axis (back to tip)."""
        return self.state.pen_R[:, :, 2]

    def pad_world_centres(self) -> np.ndarray:
        """``(E, 3, 3)`` pad sphere centres from Newton's body transforms, m (to check against :func:`hand.forward_kinematics`)."""
        body_q = self._s0.body_q.numpy().astype(float)
        sb = self.model.shape_body.numpy()[self._pad_shape]
        local = self.model.shape_transform.numpy()[self._pad_shape][..., :3].astype(float)
        return _transform_points(body_q[sb].reshape(-1, 7), local.reshape(-1, 3)).reshape(self.E, 3, 3) - self.origins[:, None]


def _transform_points(tf: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Apply transforms ``(N, 7)`` (position, quaternion xyzw) to points ``(N, 3)``."""
    R = _quat_to_matrix(tf[:, 3:].astype(float))
    return tf[:, :3] + np.einsum("nij,nj->ni", R, p)
