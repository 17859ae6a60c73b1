"""Newton backend of :class:`~softact.rigid.grasp.sim.GraspSimulator` (Featherstone, penalty contacts).

The same hand and objects as :class:`~softact.rigid.grasp.sim.PenaltyGraspSim`, built as Newton
articulations and stepped by ``newton.solvers.SolverFeatherstone`` on Warp's CPU (or CUDA) device:

* each digit is a chain of revolute joints from the world (thumb: opposition about −z, then two
  flexions about −y; index/middle: two flexions about +y), with an 8 mm fingertip sphere at the
  end of the distal link; motor torques go through ``control.joint_f``; the first-order joint model
  of the NumPy simulator becomes joint damping ``target_kd = b`` with rotor ``armature`` (light
  phalanges plus explicit damping would be unstable);
* the object is a free body (box, or cylinder with its axis along local z) with gravity off by
  default, as in the NumPy simulator;
* contact is Newton's rigid penalty model (``ke``, ``kd``, ``kf``, ``mu`` on both shapes);
* taxels use the same response kernel as the NumPy simulator, with the normal force estimated as
  ``ke · δ`` from the fingertip–object penetration ``δ`` (object signed distance at the fingertip
  centre), which is what the penalty model applies without its damping term.

Teacher actions: object force/torque enter through the free joint's ``joint_f``; fingertip forces
are mapped to joint torques with the hand's Jacobian. Warp compiles its kernels on first use (set
``WARP_CACHE_PATH``); the study uses the NumPy simulator for speed, this class for cross-checks.
"""

from __future__ import annotations

import numpy as np

from softact.rigid.grasp.hand import ThreeDigitHand
from softact.rigid.grasp.objects import GraspObject
from softact.rigid.grasp.sensing import taxel_normals
from softact.rigid.grasp.sim import Observation, SimConfig, TeacherInput


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


class NewtonGraspSim:
    """Newton (Featherstone) simulator of the three-digit hand holding one object.

    Args:
        config: Shared physics and sensor parameters (``contact_*``, ``friction``, ``joint_damping``,
            ``motor_gain``, ``torque_limit``, taxel settings, ``dt``, ``control_dt``).
        hand: Hand kinematics; default geometry if None.
        armature: Rotor inertia added to every hand joint, kg·m².
        device: Warp device (``"cpu"`` or ``"cuda"``).
        friction_damping: Newton's ``kf`` (N·s/m): friction is viscous up to the Coulomb bound
            ``μ f_n`` in Newton's penalty model, so a held object creeps under a steady load.
        graph_capture: Record one control period (collisions and substeps) as a Warp graph and
            replay it (``wp.ScopedCapture``), which removes the per-launch Python overhead.
    """

    def __init__(
        self, config: SimConfig | None = None, hand: ThreeDigitHand | None = None, *, armature: float = 2e-4,
        device: str = "cpu", graph_capture: bool = True, friction_damping: float = 100.0,
    ) -> None:
        self.config = config or SimConfig()
        self.hand = hand or ThreeDigitHand()
        self.control_dt = self.config.control_dt
        self.armature = armature
        self.device = device
        self.normals = taxel_normals(self.config.num_taxels)
        axis = np.array([np.cos(np.deg2rad(60.0)), 0.0, np.sin(np.deg2rad(60.0))])
        self._w0 = float(np.exp(self.config.taxel_kernel * (self.normals @ axis - 1.0)).sum())
        self._substeps = int(round(self.config.control_dt / self.config.dt))
        self._built_for: str | None = None
        self._use_graph = graph_capture
        self.friction_damping = friction_damping
        self._graph = None

    # ------------------------------------------------------------------ model
    def _build(self, obj: GraspObject, object_pos: np.ndarray) -> None:
        import newton
        import warp as wp

        c = self.config
        hc = self.hand.config
        l1, l2 = hc.link_lengths
        b = newton.ModelBuilder(gravity=tuple(float(g) for g in c.gravity))
        shape_cfg = newton.ModelBuilder.ShapeConfig(density=0.0, ke=c.contact_stiffness, kd=c.contact_damping, kf=self.friction_damping, mu=c.friction)
        link_mass = 0.01
        link_inertia = wp.mat33(np.eye(3) * 2e-6)

        def link(pos: np.ndarray) -> int:
            return b.add_link(xform=wp.transform(wp.vec3(*map(float, pos)), wp.quat_identity()), mass=link_mass, inertia=link_inertia)

        def rev(parent: int, child: int, at: np.ndarray, axis: tuple[float, float, float], lo: float, hi: float) -> int:
            return b.add_joint_revolute(
                parent, child, parent_xform=wp.transform(wp.vec3(*map(float, at)), wp.quat_identity()),
                child_xform=wp.transform_identity(), axis=wp.vec3(*axis), target_ke=0.0, target_kd=c.joint_damping,
                armature=self.armature, limit_lower=lo, limit_upper=hi, limit_ke=c.limit_stiffness * 10, limit_kd=0.01,
            )

        lo, hi = self.hand.lower, self.hand.upper
        self._tip_bodies = []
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
            b.add_shape_sphere(dist, xform=wp.transform(wp.vec3(0.0, 0.0, l2), wp.quat_identity()), radius=hc.tip_radius, cfg=shape_cfg)
            b.add_articulation(joints)
            self._tip_bodies.append(dist)
        inertia = obj.inertia()
        body = b.add_link(xform=wp.transform(wp.vec3(*map(float, object_pos)), wp.quat_identity()), mass=obj.mass, inertia=wp.mat33(np.diag(inertia)))
        if obj.kind == "cylinder":
            b.add_shape_cylinder(body, radius=obj.size[0], half_height=obj.size[2] / 2, cfg=shape_cfg)
        else:
            b.add_shape_box(body, hx=obj.size[0] / 2, hy=obj.size[1] / 2, hz=obj.size[2] / 2, cfg=shape_cfg)
        b.add_articulation([b.add_joint_free(body)])
        self._obj_body = body
        self.model = b.finalize(device=self.device)
        self.solver = newton.solvers.SolverFeatherstone(self.model, angular_damping=0.0)
        self.pipeline = newton.CollisionPipeline(self.model, broad_phase="nxn", reduce_contacts=False)
        self.contacts = self.pipeline.contacts()
        self.state_0, self.state_1 = self.model.state(), self.model.state()
        self.ctrl = self.model.control()
        self._graph = None
        self._built_for = obj.name

    def reset(self, obj: GraspObject, theta: np.ndarray, object_pos: np.ndarray, rng: np.random.Generator) -> Observation:
        """Build (once per object) and place hand and object; see :class:`GraspSimulator`."""
        import newton

        if self._built_for != obj.name:
            self._build(obj, object_pos)
        self.obj = obj
        self.rng = rng
        q = np.zeros(self.model.joint_coord_count)
        q[:7] = np.clip(np.asarray(theta, dtype=float), self.hand.lower, self.hand.upper)
        q[7:10] = object_pos
        q[10:14] = [0.0, 0.0, 0.0, 1.0]
        qd = np.zeros(self.model.joint_dof_count)
        for st in (self.state_0, self.state_1):
            st.joint_q.assign(q)
            st.joint_qd.assign(qd)
            newton.eval_fk(self.model, st.joint_q, st.joint_qd, st)
        self.x0 = np.asarray(object_pos, dtype=float).copy()
        self.dropped = False
        self._blown = False
        self._last_q = q.copy()
        return self._observe(TeacherInput())

    def step(self, u: np.ndarray, teacher: TeacherInput | None = None) -> Observation:
        """Apply motor command ``u`` (7,) for one control period (``dt`` substeps)."""
        c = self.config
        t_in = teacher or TeacherInput()
        theta = self.state_0.joint_q.numpy()[:7]
        _, _, jac = self.hand.fingertips(theta)
        f = np.zeros(self.model.joint_dof_count)
        f[:7] = np.clip(c.motor_gain * np.asarray(u, dtype=float), -c.torque_limit, c.torque_limit)
        f[:7] += np.einsum("jkt,jk->t", jac, t_in.tip_forces)
        f[7:10] = t_in.object_force
        f[10:13] = t_in.object_torque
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
            self.dropped = True
            self.state_0.joint_q.assign(self._last_q)
            self.state_0.joint_qd.assign(np.zeros(self.model.joint_dof_count))
            self.state_1.assign(self.state_0)
            self._blown = True
        else:
            self._last_q = q.copy()
            if np.linalg.norm(q[7:10] - self.x0) > c.drop_distance:
                self.dropped = True
        return self._observe(t_in)

    def _period(self) -> None:
        """One control period of substeps; the result always ends in the same ``state_0`` buffer."""
        for _ in range(self._substeps):
            self.pipeline.collide(self.state_0, self.contacts)
            self.state_0.clear_forces()
            self.solver.step(self.state_0, self.state_1, self.ctrl, self.contacts, self.config.dt)
            self.state_0, self.state_1 = self.state_1, self.state_0
        if self._substeps % 2 == 1:
            self.state_1.assign(self.state_0)
            self.state_0, self.state_1 = self.state_1, self.state_0

    def _observe(self, t_in: TeacherInput) -> Observation:
        c = self.config
        q = self.state_0.joint_q.numpy()
        qd = self.state_0.joint_qd.numpy()
        theta = q[:7].copy()
        pos, frames, _ = self.hand.fingertips(theta)
        x, rot = q[7:10].copy(), _quat_to_matrix(q[10:14] / np.linalg.norm(q[10:14]))
        sdf, n_local = self.obj.closest((pos - x) @ rot)
        n = n_local @ rot.T
        pen = self.hand.config.tip_radius - sdf
        fn = np.where((pen > 0) & ~self._blown, c.contact_stiffness * pen, 0.0)
        cdir = np.einsum("jkl,jk->jl", frames, -n)
        k = c.taxel_kernel
        resp = np.exp(k * (cdir @ self.normals.T - 1.0)) / self._w0
        touch_dir = t_in.touch_dir / np.linalg.norm(t_in.touch_dir, axis=1, keepdims=True)
        touch = np.exp(k * (touch_dir @ self.normals.T - 1.0)) / self._w0
        p = c.sensor_gain * (fn[:, None] * resp + np.asarray(t_in.touch)[:, None] * touch)
        p = p + self.rng.normal(c.taxel_noise_mean, c.taxel_noise_std, size=p.shape)
        self.fn = fn
        return Observation(
            theta=theta, theta_dot=qd[:7].copy(), taxels=np.maximum(p, 0.0), tip_pos=pos, tip_frames=frames,
            in_contact=fn > 0, object_pos=x, object_rot=rot, dropped=self.dropped,
        )
