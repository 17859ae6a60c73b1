"""Newton backend of :class:`~softact.rigid.grasp.sim.GraspSimulator` (default: ``SolverSteel``).

The hand and objects of :class:`~softact.rigid.grasp.sim.PenaltyGraspSim`, built as Newton
articulations and stepped by one of Newton 1.8's rigid-body solvers on Warp's CPU (or CUDA) device:

* each digit is a chain of revolute joints from the world (thumb: opposition about −z, then two
  flexions about −y; index/middle: two flexions about +y). Motor torques go through
  ``control.joint_f``. The first-order joint model of the NumPy simulator becomes joint damping
  ``target_kd = b`` with a rotor ``armature``;
* the 8 mm fingertip sphere sits at the end of the distal link on a soft pad: a D6 joint with
  three linear axes whose drive stiffness and damping are ``SimConfig.contact_stiffness`` and
  ``contact_damping`` (``compliant_pads``; otherwise the sphere is fixed to the link);
* the object is a free body (box, or cylinder with its axis along local z);
* contact and friction are the solver's own. The default, ``SolverSteel``, solves hard contacts
  with Coulomb friction by projected Gauss–Seidel, and its persistent friction patches carry the
  tangential displacement of a sticking contact across steps, so a squeezed object does not creep
  (static friction). ``SolverMuJoCo`` (CPU MuJoCo, elliptic cone, ``impratio``) is the
  alternative; ``SolverFeatherstone`` and ``SolverXPBD`` are kept for the comparison in
  ``docs/grasp.md`` (Featherstone's penalty friction is viscous, ``kf·v_t``, and lets a held
  object slide under gravity).
* taxels use the same response kernel as the NumPy simulator. With pads, the normal force per
  fingertip is the pad spring's elastic force along the object normal, ``k·max(δ·n, 0)``, as a
  capacitive skin measures pad compression (it equals the solver's contact force,
  ``SolverBase.ObservableKind.CONTACT_F``, in a quasi-static squeeze; a test checks this). Without
  pads it is that contact force projected on the contact normal, with the force-weighted contact
  normal as direction; Featherstone reports no contact force, so there it is ``ke·δ`` from the
  penetration ``δ``.

Teacher actions: object force/torque enter through the free joint's ``joint_f`` (world frame,
force first); fingertip forces are mapped to joint torques with the hand's Jacobian. The object's
linear and angular drag (``SimConfig.object_*_drag``) are applied the same way, from the velocity
at the start of each control period. Warp compiles its kernels on first use (set
``WARP_CACHE_PATH``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Literal

import numpy as np

from softact.config import require
from softact.rigid.grasp.hand import ThreeDigitHand
from softact.rigid.grasp.objects import GraspObject
from softact.rigid.grasp.sensing import taxel_normals
from softact.rigid.grasp.sim import Observation, SimConfig, TeacherInput

log = logging.getLogger(__name__)

SOLVERS = ("steel", "mujoco", "featherstone", "xpbd")


@dataclass(kw_only=True, frozen=True)
class NewtonSimConfig:
    """Solver settings of :class:`NewtonGraspSim` (physics and sensor values come from :class:`SimConfig`)."""

    solver: Literal["steel", "mujoco", "featherstone", "xpbd"] = "steel"
    """Newton solver: ``steel`` (hard contacts, static friction), ``mujoco`` (CPU MuJoCo),
    ``featherstone`` (penalty contacts, viscous friction) or ``xpbd``."""
    dt: float = 0.005
    """Physics substep, s; ``SimConfig.control_dt`` must be a multiple of it."""
    iterations: int = 20
    """Constraint-solver iterations per substep (Steel PGS, MuJoCo, XPBD)."""
    armature: float = 2e-4
    """Rotor inertia added to every hand joint, kg·m²."""
    link_mass: float = 0.01
    """Mass of each phalanx, kg (inertia 2·10⁻⁶ kg·m² about every axis)."""
    friction_damping: float = 100.0
    """Featherstone only: Newton's penalty friction gain ``kf``, N·s/m."""
    mujoco_impratio: float = 100.0
    """MuJoCo only: ratio of frictional to normal constraint impedance (higher: less creep)."""
    mujoco_cone: Literal["elliptic", "pyramidal"] = "elliptic"
    """MuJoCo only: friction cone."""
    compliant_pads: bool = True
    """Mount each fingertip sphere on a three-axis linear spring of stiffness
    ``SimConfig.contact_stiffness`` and damping ``SimConfig.contact_damping`` (the soft pad). Hard
    contacts alone leave the force loop of Eq. 9 no compliance, and it oscillates."""
    pad_mass: float = 0.002
    """Mass of each fingertip sphere on its pad spring, kg."""
    pad_travel: float = 0.005
    """Limit of the pad deflection along each axis, m."""
    contact_tolerance: float = 2e-4
    """A fingertip counts as touching when its sphere is within this distance of the object, m."""
    graph_capture: bool = True
    """Record one control period as a Warp graph and replay it (Warp-kernel solvers only; the CPU
    MuJoCo backend calls C code and is never captured)."""
    device: str = "cpu"
    """Warp device (``"cpu"`` or ``"cuda"``)."""

    def __post_init__(self) -> None:
        require(self.solver in SOLVERS, "solver", f"expected one of {SOLVERS}, got {self.solver!r}")
        for name in ("dt", "armature", "link_mass", "mujoco_impratio", "pad_mass", "pad_travel", "contact_tolerance"):
            require(getattr(self, name) > 0, name, f"must be > 0, got {getattr(self, name)}")
        require(self.iterations >= 1, "iterations", f"must be >= 1, got {self.iterations}")
        require(self.friction_damping >= 0, "friction_damping", f"must be >= 0 N·s/m, got {self.friction_damping}")
        require(self.mujoco_cone in ("elliptic", "pyramidal"), "mujoco_cone", f"expected elliptic or pyramidal, got {self.mujoco_cone!r}")


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def tip_contact_forces(
    count: int, shape0: np.ndarray, shape1: np.ndarray, normal: np.ndarray, force: np.ndarray, tip_shapes: tuple[int, ...], object_shape: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Normal force and contact direction of each fingertip from Newton's contact arrays.

    Args:
        count: Number of live rigid contacts.
        shape0, shape1: ``(>= count,)`` shape indices of each contact.
        normal: ``(>= count, 3)`` unit normals pointing from shape 0 toward shape 1.
        force: ``(>= count, 3)`` contact force on shape 0's body, N (world frame).
        tip_shapes: Shape index of each fingertip sphere.
        object_shape: Shape index of the object.

    Returns:
        ``(fn (n_tips,) N, direction (n_tips, 3))``: the summed compressive normal force and the
        force-weighted unit direction from the fingertip toward the object (world frame; +x where
        a tip has no contact).
    """
    s0, s1 = shape0[:count], shape1[:count]
    nrm, f = normal[:count], force[:count]
    # For either ordering, the compressive normal force is −f·n, and the direction from the tip
    # toward the object is +n when the tip is shape 0 and −n when it is shape 1.
    fn_c = np.maximum(-np.einsum("ij,ij->i", f, nrm), 0.0)
    fn = np.zeros(len(tip_shapes))
    direction = np.tile(np.array([1.0, 0.0, 0.0]), (len(tip_shapes), 1))
    for j, tip in enumerate(tip_shapes):
        as0 = (s0 == tip) & (s1 == object_shape)
        as1 = (s1 == tip) & (s0 == object_shape)
        if not (as0.any() or as1.any()):
            continue
        fn[j] = fn_c[as0].sum() + fn_c[as1].sum()
        d = (fn_c[as0, None] * nrm[as0]).sum(axis=0) - (fn_c[as1, None] * nrm[as1]).sum(axis=0)
        norm = np.linalg.norm(d)
        if norm > 1e-12:
            direction[j] = d / norm
    return fn, direction


class NewtonGraspSim:
    """Newton simulator of the three-digit hand holding one object.

    Args:
        config: Shared physics and sensor parameters (``friction``, ``joint_damping``,
            ``motor_gain``, ``torque_limit``, ``gravity``, object drag, taxel settings,
            ``control_dt``; ``contact_stiffness``/``contact_damping`` are the pad spring, and
            Featherstone's penalty contact). ``SimConfig.dt`` is the NumPy simulator's step and
            is not used.
        hand: Hand kinematics; default geometry if None.
        newton_config: Solver settings.

    Raises:
        ConfigError: ``control_dt`` is not a multiple of the Newton substep.
    """

    def __init__(self, config: SimConfig | None = None, hand: ThreeDigitHand | None = None, newton_config: NewtonSimConfig | None = None) -> None:
        self.config = config or SimConfig()
        self.hand = hand or ThreeDigitHand()
        self.ncfg = newton_config or NewtonSimConfig()
        self.control_dt = self.config.control_dt
        ratio = self.control_dt / self.ncfg.dt
        require(abs(ratio - round(ratio)) < 1e-9 and ratio >= 1, "newton.dt", f"sim.control_dt={self.control_dt} s must be a positive multiple of the Newton substep {self.ncfg.dt} s")
        self._substeps = round(ratio)
        self.normals = taxel_normals(self.config.num_taxels)
        axis = np.array([np.cos(np.deg2rad(60.0)), 0.0, np.sin(np.deg2rad(60.0))])
        self._w0 = float(np.exp(self.config.taxel_kernel * (self.normals @ axis - 1.0)).sum())
        self._built_for: str | None = None
        self._graph = None
        self._use_graph = self.ncfg.graph_capture and self.ncfg.solver != "mujoco"

    # ------------------------------------------------------------------ model
    def _build(self, obj: GraspObject, object_pos: np.ndarray) -> None:
        from softact.sim.warp_setup import init_warp

        init_warp()
        import newton
        import warp as wp

        c, nc = self.config, self.ncfg
        hc = self.hand.config
        l1, l2 = hc.link_lengths
        b = newton.ModelBuilder(gravity=tuple(float(g) for g in c.gravity))
        shape_cfg = newton.ModelBuilder.ShapeConfig(density=0.0, ke=c.contact_stiffness, kd=c.contact_damping, kf=nc.friction_damping, mu=c.friction)
        link_inertia = wp.mat33(np.eye(3) * 2e-6)

        def link(pos: np.ndarray) -> int:
            return b.add_link(xform=wp.transform(wp.vec3(*map(float, pos)), wp.quat_identity()), mass=nc.link_mass, inertia=link_inertia)

        def rev(parent: int, child: int, at: np.ndarray, axis: tuple[float, float, float], lo: float, hi: float) -> int:
            return b.add_joint_revolute(
                parent, child, parent_xform=wp.transform(wp.vec3(*map(float, at)), wp.quat_identity()),
                child_xform=wp.transform_identity(), axis=wp.vec3(*axis), target_ke=0.0, target_kd=c.joint_damping,
                armature=nc.armature, limit_lower=lo, limit_upper=hi, limit_ke=c.limit_stiffness * 10, limit_kd=0.01,
            )

        lo, hi = self.hand.lower, self.hand.upper
        pad_axes = [
            newton.ModelBuilder.JointDofConfig(
                axis=ax, target_ke=c.contact_stiffness, target_kd=c.contact_damping, limit_lower=-nc.pad_travel, limit_upper=nc.pad_travel,
                limit_ke=c.contact_stiffness * 10, limit_kd=c.contact_damping,
            )
            for ax in ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        ]
        tips, tip_bodies, hand_joints, pad_joints = [], [], [], []
        for digit in range(3):
            base = self.hand.bases[digit]
            joints = []
            flex_axis = (0.0, -1.0, 0.0) if digit == 0 else (0.0, 1.0, 0.0)
            parent = -1
            at = base
            if digit == 0:
                opp = link(base)
                joints.append(rev(-1, opp, base, (0.0, 0.0, -1.0), lo[0], hi[0]))
                parent, at = opp, np.zeros(3)
            a, bb = (1, 2) if digit == 0 else ((3, 4) if digit == 1 else (5, 6))
            prox = link(base)
            joints.append(rev(parent, prox, at, flex_axis, lo[a], hi[a]))
            dist = link(base + np.array([0.0, 0.0, l1]))
            joints.append(rev(prox, dist, np.array([0.0, 0.0, l1]), flex_axis, lo[bb], hi[bb]))
            hand_joints += joints
            if nc.compliant_pads:
                # The fingertip sphere sits on a three-axis linear spring (the soft pad): contact
                # stays hard, with the solver's static friction, and the pad's deflection gives the
                # contact compliance and the force the taxels read.
                pad = b.add_link(xform=wp.transform(wp.vec3(*map(float, base + np.array([0.0, 0.0, l1 + l2]))), wp.quat_identity()), mass=nc.pad_mass, inertia=wp.mat33(np.eye(3) * 1e-8))
                joints.append(b.add_joint_d6(dist, pad, linear_axes=pad_axes, parent_xform=wp.transform(wp.vec3(0.0, 0.0, l2), wp.quat_identity()), child_xform=wp.transform_identity()))
                pad_joints.append(joints[-1])
                tips.append(b.add_shape_sphere(pad, radius=hc.tip_radius, cfg=shape_cfg))
                tip_bodies.append(pad)
            else:
                tips.append(b.add_shape_sphere(dist, xform=wp.transform(wp.vec3(0.0, 0.0, l2), wp.quat_identity()), radius=hc.tip_radius, cfg=shape_cfg))
            b.add_articulation(joints)
        body = b.add_link(xform=wp.transform(wp.vec3(*map(float, object_pos)), wp.quat_identity()), mass=obj.mass, inertia=wp.mat33(np.diag(obj.inertia())))
        if obj.kind == "cylinder":
            self._obj_shape = b.add_shape_cylinder(body, radius=obj.size[0], half_height=obj.size[2] / 2, cfg=shape_cfg)
        else:
            self._obj_shape = b.add_shape_box(body, hx=obj.size[0] / 2, hy=obj.size[1] / 2, hz=obj.size[2] / 2, cfg=shape_cfg)
        free = b.add_joint_free(body)
        b.add_articulation([free])
        self._tip_shapes = tuple(int(t) for t in tips)
        self._tip_bodies = np.array(tip_bodies, dtype=int)
        self.model = b.finalize(device=nc.device)
        q_start, qd_start = self.model.joint_q_start.numpy(), self.model.joint_qd_start.numpy()
        self._iq = np.array([q_start[j] for j in hand_joints])  # θ coordinates (7,)
        self._iqd = np.array([qd_start[j] for j in hand_joints])
        self._ipad = np.array([q_start[j] + k for j in pad_joints for k in range(3)], dtype=int).reshape(-1, 3)  # (3, 3) or (0, 3)
        self._iobj = int(q_start[free])  # position (3) then quaternion xyzw (4)
        self._iobjd = int(qd_start[free])  # linear (3) then angular (3) velocity
        self.solver = self._make_solver(newton)
        self.pipeline = newton.CollisionPipeline(self.model, broad_phase="nxn", reduce_contacts=False)
        self.contacts = self.pipeline.contacts()
        self.observables = None
        if nc.solver != "featherstone":
            self.observables = self.solver.observables({newton.solvers.SolverBase.ObservableKind.CONTACT_F}, contacts=self.contacts)
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.ctrl = self.model.control()
        self._graph = None
        self._built_for = obj.name
        log.debug("built Newton grasp model for %s with %s (%d substeps of %.4f s)", obj.name, nc.solver, self._substeps, nc.dt)

    def _make_solver(self, newton):
        nc = self.ncfg
        if nc.solver == "steel":
            return newton.solvers.SolverSteel(self.model, iterations=nc.iterations, enable_joint_limits=True, articulation_constraint_max=64)
        if nc.solver == "mujoco":
            return newton.solvers.SolverMuJoCo(self.model, use_mujoco_cpu=nc.device == "cpu", cone=nc.mujoco_cone, impratio=nc.mujoco_impratio, iterations=nc.iterations)
        if nc.solver == "xpbd":
            return newton.solvers.SolverXPBD(self.model, iterations=nc.iterations)
        return newton.solvers.SolverFeatherstone(self.model, angular_damping=0.0)

    def reset(self, obj: GraspObject, theta: np.ndarray, object_pos: np.ndarray, rng: np.random.Generator) -> Observation:
        """Build (once per object) and place hand and object; see :class:`GraspSimulator`."""
        import newton

        if self._built_for != obj.name:
            self._build(obj, object_pos)
        self.obj = obj
        self.rng = rng
        q = np.zeros(self.model.joint_coord_count)
        q[self._iq] = np.clip(np.asarray(theta, dtype=float), self.hand.lower, self.hand.upper)
        q[self._iobj:self._iobj + 3] = object_pos
        q[self._iobj + 3:self._iobj + 7] = [0.0, 0.0, 0.0, 1.0]
        qd = np.zeros(self.model.joint_dof_count)
        for st in (self.state_0, self.state_1):
            st.joint_q.assign(q)
            st.joint_qd.assign(qd)
            newton.eval_fk(self.model, st.joint_q, st.joint_qd, st)
        if self.ncfg.solver == "steel":
            self.solver.reset(self.state_0)  # drop friction anchors and warm starts of the last episode
        self.x0 = np.asarray(object_pos, dtype=float).copy()
        self.dropped = False
        self._blown = False
        self._last_q = q.copy()
        self.fn = np.zeros(3)
        self._dir = np.tile(np.array([1.0, 0.0, 0.0]), (3, 1))
        self._read_contacts()
        return self._observe(TeacherInput())

    def _object_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        quat = q[self._iobj + 3:self._iobj + 7]
        return q[self._iobj:self._iobj + 3].copy(), _quat_to_matrix(quat / np.linalg.norm(quat))

    def step(self, u: np.ndarray, teacher: TeacherInput | None = None) -> Observation:
        """Apply motor command ``u`` (7,) for one control period (``control_dt / newton.dt`` substeps)."""
        c = self.config
        t_in = teacher or TeacherInput()
        q = self.state_0.joint_q.numpy()
        qd = self.state_0.joint_qd.numpy()
        _, _, jac = self.hand.fingertips(q[self._iq])
        f = np.zeros(self.model.joint_dof_count)
        tau = np.clip(c.motor_gain * np.asarray(u, dtype=float), -c.torque_limit, c.torque_limit)
        f[self._iqd] = tau + np.einsum("jkt,jk->t", jac, t_in.tip_forces)
        o = self._iobjd
        f[o:o + 3] = np.asarray(t_in.object_force, dtype=float) - c.object_linear_drag * qd[o:o + 3]
        f[o + 3:o + 6] = np.asarray(t_in.object_torque, dtype=float) - c.object_angular_drag * qd[o + 3:o + 6]
        self.ctrl.joint_f.assign(f)
        if self._use_graph:
            import warp as wp

            if self._graph is None:
                with wp.ScopedCapture(device=self.model.device) as capture:
                    self._period()
                self._graph = capture.graph
            wp.capture_launch(self._graph)
        else:
            self._period()
        q = self.state_0.joint_q.numpy()
        if not np.all(np.isfinite(q)):
            # A blown-up step (the object thrown out of the grasp): report it as dropped, hand and
            # object frozen at the last finite state.
            log.warning("Newton grasp step produced non-finite joint coordinates; object marked dropped")
            self.dropped = True
            self.state_0.joint_q.assign(self._last_q)
            self.state_0.joint_qd.assign(np.zeros(self.model.joint_dof_count))
            self.state_1.assign(self.state_0)
            self._blown = True
        else:
            self._last_q = q.copy()
            if np.linalg.norm(self._object_pose(q)[0] - self.x0) > c.drop_distance:
                self.dropped = True
        self._read_contacts()
        return self._observe(t_in)

    def _period(self) -> None:
        """One control period of substeps; the result always ends in the same ``state_0`` buffer."""
        import newton

        dt = self.ncfg.dt
        for _ in range(self._substeps):
            self.pipeline.collide(self.state_0, self.contacts)
            self.state_0.clear_forces()
            if self.observables is not None:
                self.solver.step(self.state_0, self.state_1, self.ctrl, self.contacts, dt, observables=self.observables)
            else:
                self.solver.step(self.state_0, self.state_1, self.ctrl, self.contacts, dt)
            self.state_0, self.state_1 = self.state_1, self.state_0
        if self.ncfg.solver == "xpbd":
            # XPBD integrates maximal coordinates; recover the joint coordinates the hand reads.
            newton.eval_ik(self.model, self.state_0, self.state_0.joint_q, self.state_0.joint_qd)
        if self._substeps % 2 == 1:
            self.state_1.assign(self.state_0)
            self.state_0, self.state_1 = self.state_1, self.state_0

    def pad_deflection(self) -> np.ndarray:
        """``(3, 3)`` displacement of each fingertip sphere from its place on the distal link, m (world frame).

        Zero without compliant pads.
        """
        if self._ipad.size == 0:
            return np.zeros((3, 3))
        q = self.state_0.joint_q.numpy()
        pos, _, _ = self.hand.fingertips(q[self._iq])
        import newton

        newton.eval_fk(self.model, self.state_0.joint_q, self.state_0.joint_qd, self.state_0)
        body_q = self.state_0.body_q.numpy()
        return body_q[self._tip_bodies, :3] - pos

    def _read_contacts(self) -> None:
        """Per-fingertip normal force (N) and contact direction (world) after the last substep."""
        if self._blown:
            self.fn = np.zeros(3)
            return
        c = self.config
        q = self.state_0.joint_q.numpy()
        pos, _, _ = self.hand.fingertips(q[self._iq])
        x, rot = self._object_pose(q)
        rho = self.hand.config.tip_radius
        if self._ipad.size:
            # Soft pads: the taxels read the pad spring's elastic force along the contact normal.
            centre = pos + self.pad_deflection()
            sdf, n_local = self.obj.closest((centre - x) @ rot)
            n = n_local @ rot.T
            touching = sdf <= rho + self.ncfg.contact_tolerance
            press = np.einsum("jk,jk->j", centre - pos, n)
            self.fn = np.where(touching, c.contact_stiffness * np.maximum(press, 0.0), 0.0)
            self._dir = -n
            return
        if self.observables is None:
            # Featherstone: penalty force k·δ from the penetration of each fingertip sphere.
            sdf, n_local = self.obj.closest((pos - x) @ rot)
            self.fn = np.where(rho - sdf > 0, c.contact_stiffness * (rho - sdf), 0.0)
            self._dir = -(n_local @ rot.T)
            return
        ct = self.contacts
        n_live = int(ct.rigid_contact_count.numpy()[0])
        force = self.observables.contact_f.numpy()[:n_live, :3]
        self.fn, direction = tip_contact_forces(
            n_live, ct.rigid_contact_shape0.numpy(), ct.rigid_contact_shape1.numpy(), ct.rigid_contact_normal.numpy(), force, self._tip_shapes, self._obj_shape,
        )
        self._dir = np.where((self.fn > 0)[:, None], direction, self._dir)

    def _observe(self, t_in: TeacherInput) -> Observation:
        c = self.config
        q = self.state_0.joint_q.numpy()
        qd = self.state_0.joint_qd.numpy()
        theta = q[self._iq].copy()
        pos, frames, _ = self.hand.fingertips(theta)
        x, rot = self._object_pose(q)
        cdir = np.einsum("jkl,jk->jl", frames, self._dir)
        k = c.taxel_kernel
        resp = np.exp(k * (cdir @ self.normals.T - 1.0)) / self._w0
        touch_dir = t_in.touch_dir / np.linalg.norm(t_in.touch_dir, axis=1, keepdims=True)
        touch = np.exp(k * (touch_dir @ self.normals.T - 1.0)) / self._w0
        p = c.sensor_gain * (self.fn[:, None] * resp + np.asarray(t_in.touch)[:, None] * touch)
        p = p + self.rng.normal(c.taxel_noise_mean, c.taxel_noise_std, size=p.shape)
        return Observation(
            theta=theta, theta_dot=qd[self._iqd].copy(), taxels=np.maximum(p, 0.0), tip_pos=pos, tip_frames=frames,
            in_contact=self.fn > 0, object_pos=x, object_rot=rot, dropped=self.dropped,
        )
