"""Runtime of the soft-hand simulator: stepping, actuation, kinematic EE pose, reset, observations.

Typical use::

    sim = HandSimBuilder(HandSimConfig(), num_worlds=4).finalize(device="cpu")
    sim.set_actuation(tau)            # (N_f, A) or (W, N_f, A), N·m
    sim.step(100)                     # 100 × dt
    obs = sim.observe()               # dict of NumPy arrays (world frame)

Every world is an independent copy of the same hand and scene. Stepping one ``dt`` runs the
collision pipeline once, then ``solver.substeps`` VBD steps of ``dt / substeps``; with
``graph_capture`` the whole ``dt`` is recorded once as a Warp graph and replayed.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from softact.errors import InputError
from softact.sim.builder import WorldLayout, add_hand, matrix_to_quat_xyzw, quat_xyzw_to_matrix
from softact.sim.config import TILE_SOLVE_MAX_NODES, HandSimConfig

log = logging.getLogger(__name__)


class HandSimBuilder:
    """Builds ``num_worlds`` independent copies of one hand scene.

    Args:
        config: The hand and scene.
        num_worlds: Number of independent worlds in the model (>= 1).
    """

    def __init__(self, config: HandSimConfig, num_worlds: int = 1) -> None:
        if num_worlds < 1:
            raise InputError(f"num_worlds: expected an integer >= 1, got {num_worlds}")
        self.config = config
        self.num_worlds = int(num_worlds)

    def build(self):  # -> tuple[newton.ModelBuilder, WorldLayout]
        """Return the multi-world ``ModelBuilder`` and the per-world layout.

        The world is graph-coloured once (VBD needs it) and replicated; ``replicate`` merges the
        per-world colour groups, so the big builder is never re-coloured.
        """
        import newton

        cfg = self.config
        world = newton.ModelBuilder(gravity=tuple(cfg.gravity))
        layout = add_hand(world, cfg)
        world.color()
        builder = newton.ModelBuilder(gravity=tuple(cfg.gravity))
        builder.replicate(world, self.num_worlds)
        return builder, layout

    def finalize(self, device: str | None = None) -> "HandSim":
        """Build (each world graph-coloured for VBD), finalize on ``device`` and return the runtime."""
        builder, layout = self.build()
        model = builder.finalize(device=device)
        return HandSim(self.config, model, layout, self.num_worlds)


@dataclass(frozen=True)
class Observation:
    """One snapshot of all worlds (world frame, SI units).

    Attributes:
        time: Simulated time since the last reset, s.
        fingertip_pos: ``(W, N_f, 3)``, m.
        fingertip_vel: ``(W, N_f, 3)``, m/s.
        joint_angles: ``(W, N_f, J, 3)`` D6 coordinates (x bend, y bend, twist) of each spine joint, rad.
        object_pose: ``(W, O, 7)`` position (m) and quaternion (x, y, z, w) of each object.
        contact_force: ``(W, N_f, 3)`` total contact force (normal and friction) on each finger from
            objects and the ground, N (see :meth:`HandSim.contact_forces`).
    """

    time: float
    fingertip_pos: np.ndarray
    fingertip_vel: np.ndarray
    joint_angles: np.ndarray
    object_pose: np.ndarray
    contact_force: np.ndarray


def relative_d6_angles(r_parent: np.ndarray, r_child: np.ndarray) -> np.ndarray:
    """Spine-joint angles (x bend a, y bend b, twist c) with ``R_parent^T R_child = Rx(a) Rz(c) Ry(b)``
    (the D6 axis order, see :mod:`softact.sim.builder`), ``(..., 3)``, rad; ``|c| <= π/2``."""
    r = np.swapaxes(r_parent, -1, -2) @ r_child
    c = np.arcsin(np.clip(-r[..., 0, 1], -1.0, 1.0))
    a = np.arctan2(r[..., 2, 1], r[..., 1, 1])
    b = np.arctan2(r[..., 0, 2], r[..., 0, 0])
    return np.stack([a, b, c], axis=-1)


class HandSim:
    """A finalized multi-world soft-hand model with its VBD solver.

    Attributes:
        config: The scene config.
        model: The ``newton.Model``.
        layout: Per-world entity indices.
        num_worlds: Number of independent worlds ``W``.
        tile_solve: Whether VBD's tiled particle solve is used (``solver.tile_solve``, resolved;
            CUDA only).
    """

    def __init__(self, config: HandSimConfig, model, layout: WorldLayout, num_worlds: int) -> None:
        import newton
        import warp as wp

        self.config = config
        self.model = model
        self.layout = layout
        self.num_worlds = num_worlds
        self.device = model.device
        sc = config.solver
        model.soft_contact_ke = sc.soft_contact_ke
        model.soft_contact_kd = sc.soft_contact_kd
        model.soft_contact_mu = config.friction
        tile = sc.tile_solve if sc.tile_solve is not None else model.particle_count <= TILE_SOLVE_MAX_NODES
        self.tile_solve = bool(tile) and model.device.is_cuda  # SolverVBD tiles on CUDA only
        self.solver = newton.solvers.SolverVBD(model, iterations=sc.iterations, particle_enable_self_contact=False,
                                               particle_enable_tile_solve=self.tile_solve)
        self.pipeline = newton.CollisionPipeline(model, broad_phase="nxn", soft_contact_gap=sc.rigid_gap)
        self.contacts = self.pipeline.contacts()
        # The solver evaluates every contact's wrench (normal and friction, its own force law) at
        # the end of the last substep of each dt into this array; see contact_forces().
        self.observables = self.solver.observables({self.solver.ObservableKind.CONTACT_F}, contacts=self.contacts)
        self.state_0 = model.state()
        self.state_1 = model.state()
        self.control = model.control()
        self._initial = model.state()
        self._initial.assign(self.state_0)
        self._target0 = self.control.joint_target_q.numpy().copy()
        fc = config.finger
        w = np.arange(num_worlds)
        self._target_idx = layout.joint_target_index[None] + (w * layout.coords_per_world)[:, None, None, None]
        self._tip_bodies = layout.spine_bodies[:, -1][None] + (w * layout.bodies_per_world)[:, None]
        self._spine_bodies = layout.spine_bodies[None] + (w * layout.bodies_per_world)[:, None, None]
        self._obj_bodies = layout.object_bodies[None] + (w * layout.bodies_per_world)[:, None]
        self._fixed = layout.fixed_particles[None] + (w * layout.particles_per_world)[:, None]
        self._finger_particles = layout.finger_particles[None] + (w * layout.particles_per_world)[:, None, None]
        self._particle_finger = np.full(layout.particles_per_world, -1, dtype=np.int64)
        for k, idx in enumerate(layout.finger_particles):
            self._particle_finger[idx] = k
        self._body_finger = np.full(layout.bodies_per_world, -1, dtype=np.int64)
        for k, bodies in enumerate(layout.spine_bodies):
            self._body_finger[bodies] = k
        self._stiffness = fc.joint_stiffness
        self._limit = fc.torque_limit
        self.actuation = np.zeros((num_worlds, config.num_fingers, fc.actuation_dim))
        self.ee_pose = np.tile(np.r_[config.ee_position, config.ee_quaternion], (num_worlds, 1))
        self.time = 0.0
        self._graph = None
        self._use_graph = sc.graph_capture
        self._wp = wp

    # -- actuation and kinematic base --------------------------------------------------------
    def set_actuation(self, actuation: np.ndarray) -> None:
        """Set bending torques, ``(N_f, A)`` (all worlds) or ``(W, N_f, A)``, N·m, clipped to the limits.

        Ordering per finger: ``[τx_1, τy_1, τx_2, τy_2, ...]`` from the base joint outward.
        """
        tau = np.asarray(actuation, dtype=float)
        shape = (self.config.num_fingers, self.config.actuation_dim)
        if tau.shape == shape:
            tau = np.broadcast_to(tau, (self.num_worlds, *shape))
        if tau.shape != (self.num_worlds, *shape):
            raise InputError(f"actuation: expected shape {shape} or ({self.num_worlds}, {shape[0]}, {shape[1]}) (N·m), got {tau.shape}")
        if not np.all(np.isfinite(tau)):
            raise InputError("actuation: contains NaN or inf")
        tau = np.clip(tau, -self._limit, self._limit)
        self.actuation = tau.copy()
        target = self.control.joint_target_q.numpy()
        theta = (tau / self._stiffness).reshape(self.num_worlds, shape[0], -1, 2)
        target[self._target_idx.reshape(-1)] = theta.reshape(-1)
        self.control.joint_target_q.assign(target)

    def set_ee_pose(self, position: np.ndarray, quaternion: np.ndarray, *, teleport: bool = False) -> None:
        """Move the kinematic hand base: position ``(3,)`` or ``(W, 3)`` m, quaternion (x, y, z, w) ``(4,)`` or ``(W, 4)``.

        By default only the fixed FEM nodes and the base capsules are placed (rigidly); call it every
        step with small increments to move the hand smoothly (the soft body follows through the
        solver). A large jump this way leaves the free nodes behind: the strain that makes is released
        violently (an 8 cm, 90° jump of a bent finger's base gave it 3.9 J of kinetic energy in the next
        1 ms step, the carried finger 8·10⁻⁵ J) and can drive the state non-finite.

        Args:
            position: EE position(s), m.
            quaternion: EE orientation(s), unit quaternions (x, y, z, w).
            teleport: Carry the whole hand rigidly with the base instead: every FEM node and spine
                capsule keeps its pose and velocity relative to the EE frame (velocities rotated with
                it), and the solver's motion history is cleared so the jump is not read as a velocity.
                Use it to place the hand at a trajectory's first pose; objects stay where they are.
        """
        p = np.broadcast_to(np.asarray(position, dtype=float), (self.num_worlds, 3))
        q = np.broadcast_to(np.asarray(quaternion, dtype=float), (self.num_worlds, 4))
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
            raise InputError("set_ee_pose: position/quaternion contain NaN or inf")
        rot = quat_xyzw_to_matrix(q)
        if teleport:
            self._carry_hand(p, rot)
        lay = self.layout
        fixed = p[:, None, :] + np.einsum("wab,nb->wna", rot, lay.fixed_local)
        base_r = np.einsum("wab,kbc->wkac", rot, lay.base_local[:, :3, :3])
        base_p = p[:, None, :] + np.einsum("wab,kb->wka", rot, lay.base_local[:, :3, 3])
        base_q = np.concatenate([base_p, matrix_to_quat_xyzw(base_r)], axis=-1)
        for st in (self.state_0, self.state_1):
            if self._fixed.size:
                pq = st.particle_q.numpy()
                pq[self._fixed.reshape(-1)] = fixed.reshape(-1, 3)
                st.particle_q.assign(pq)
            bq = st.body_q.numpy()
            bq[self._spine_bodies[:, :, 0].reshape(-1)] = base_q.reshape(-1, 7)
            st.body_q.assign(bq)
        self.ee_pose = np.concatenate([p, q], axis=-1)

    def _carry_hand(self, p: np.ndarray, rot: np.ndarray) -> None:
        """Move every hand node and spine body of each world rigidly from its current EE pose to ``p`` ``(W, 3)``, ``rot`` ``(W, 3, 3)``."""
        p0, r0 = self.ee_pose[:, :3], quat_xyzw_to_matrix(self.ee_pose[:, 3:])
        rel = rot @ np.swapaxes(r0, -1, -2)  # (W, 3, 3): world-frame rotation of the jump
        parts = self._finger_particles.reshape(self.num_worlds, -1)
        bodies = self._spine_bodies.reshape(self.num_worlds, -1)
        for st in (self.state_0, self.state_1):
            if parts.size:
                pq, pd = st.particle_q.numpy(), st.particle_qd.numpy()
                pq[parts] = p[:, None] + np.einsum("wab,wnb->wna", rel, pq[parts] - p0[:, None])
                pd[parts] = np.einsum("wab,wnb->wna", rel, pd[parts])
                st.particle_q.assign(pq)
                st.particle_qd.assign(pd)
            bq, bd = st.body_q.numpy(), st.body_qd.numpy()
            pos = p[:, None] + np.einsum("wab,wnb->wna", rel, bq[bodies, :3] - p0[:, None])
            r = np.einsum("wab,wnbc->wnac", rel, quat_xyzw_to_matrix(bq[bodies, 3:]))
            bq[bodies] = np.concatenate([pos, matrix_to_quat_xyzw(r)], axis=-1)
            bd[bodies, :3] = np.einsum("wab,wnb->wna", rel, bd[bodies, :3])
            bd[bodies, 3:] = np.einsum("wab,wnb->wna", rel, bd[bodies, 3:])
            st.body_q.assign(bq)
            st.body_qd.assign(bd)
        self._forget_motion()  # the jump is no velocity

    def _forget_motion(self) -> None:
        """Clear VBD's pose history and the collision pipeline's contact matching after an authored pose change."""
        self.solver.reset(self.state_0, flags=0)
        self.pipeline.reset_contact_matching()

    # -- stepping --------------------------------------------------------------------------
    def _simulate_dt(self) -> None:
        sc = self.config.solver
        h = sc.dt / sc.substeps
        self.pipeline.collide(self.state_0, self.contacts)
        for i in range(sc.substeps):
            self.state_0.clear_forces()
            last = i == sc.substeps - 1
            self.solver.step(self.state_0, self.state_1, self.control, self.contacts, h,
                             observables=self.observables if last else None)
            self.state_0, self.state_1 = self.state_1, self.state_0
        if sc.substeps % 2 == 1:  # keep the result in the same buffer so a captured graph replays
            self.state_1.assign(self.state_0)
            self.state_0, self.state_1 = self.state_1, self.state_0

    def step(self, num_steps: int = 1) -> None:
        """Advance every world by ``num_steps × dt``."""
        wp = self._wp
        for _ in range(int(num_steps)):
            if self._use_graph:
                if self._graph is None:
                    with wp.ScopedCapture(device=self.device) as capture:
                        self._simulate_dt()
                    self._graph = capture.graph
                    # Capturing records the kernels without running them (checked against an
                    # uncaptured run); the launch below performs the first step.
                wp.capture_launch(self._graph)
            else:
                self._simulate_dt()
            self.time += self.config.solver.dt

    def reset(self) -> None:
        """Restore the initial state, zero actuation and the initial EE pose."""
        self.state_0.assign(self._initial)
        self.state_1.assign(self._initial)
        self._forget_motion()  # the restored pose is no motion
        self.control.joint_target_q.assign(self._target0)
        self.observables.contact_f.zero_()
        self.actuation[:] = 0.0
        self.ee_pose = np.tile(np.r_[self.config.ee_position, self.config.ee_quaternion], (self.num_worlds, 1))
        self.time = 0.0

    # -- observations ----------------------------------------------------------------------
    def fingertip_positions(self) -> np.ndarray:
        """Fingertips ``(W, N_f, 3)``, m, world frame (the last capsule's tip point)."""
        bq = self.state_0.body_q.numpy()[self._tip_bodies]  # (W, N_f, 7)
        rot = quat_xyzw_to_matrix(bq[..., 3:])
        return bq[..., :3] + rot @ self.layout.tip_point

    def fingertip_positions_ee(self) -> np.ndarray:
        """Fingertips ``(W, N_f, 3)``, m, in each world's EE frame."""
        p, rot = self.ee_pose[:, :3], quat_xyzw_to_matrix(self.ee_pose[:, 3:])
        return np.einsum("wba,wnb->wna", rot, self.fingertip_positions() - p[:, None, :])

    def observe(self) -> Observation:
        """All observations of every world (see :class:`Observation`)."""
        bq = self.state_0.body_q.numpy()
        bqd = self.state_0.body_qd.numpy()
        tips = self.fingertip_positions()
        com = self.model.body_com.numpy()
        tb = self._tip_bodies
        rot = quat_xyzw_to_matrix(bq[tb][..., 3:])
        com_w = bq[tb][..., :3] + np.einsum("wnab,wnb->wna", rot, com[tb])
        v, omega = bqd[tb][..., :3], bqd[tb][..., 3:]
        tip_vel = v + np.cross(omega, tips - com_w)
        rs = quat_xyzw_to_matrix(bq[self._spine_bodies][..., 3:])  # (W, N_f, C, 3, 3)
        angles = relative_d6_angles(rs[:, :, :-1], rs[:, :, 1:])
        obj = bq[self._obj_bodies] if self._obj_bodies.size else np.zeros((self.num_worlds, 0, 7))
        return Observation(self.time, tips, tip_vel, angles, obj, self.contact_forces())

    def contact_forces(self) -> np.ndarray:
        """Total contact force (normal and friction) on each finger from objects and the ground, ``(W, N_f, 3)``, N.

        World frame. The solver evaluates every contact record with its own force law (penalty
        normal force plus regularised Coulomb friction, the per-contact stiffness VBD ramps up
        during the solve) at the end of the last substep of the latest ``dt``
        (``SolverVBD`` observable ``CONTACT_F``). Summed per finger: contacts of the finger's FEM
        nodes with object and ground shapes, plus contacts of its spine capsules with object and
        ground shapes (the spine sits inside the soft body, so these occur only under deep
        indentation). Contacts between two fingers' spines are internal to the hand and not
        counted. Zero before the first step.
        """
        out = np.zeros((self.num_worlds, self.config.num_fingers, 3))
        c = self.contacts
        wrench = self.observables.contact_f.numpy()  # (rigid_contact_max + soft_contact_max, 6): force, torque
        lay = self.layout
        if c.soft_contact_max > 0 and self.model.particle_count > 0:
            n = min(int(c.soft_contact_count.numpy()[0]), c.soft_contact_max)
            if n > 0:
                part = c.soft_contact_indices.numpy()[:n, 0]  # every corner of a record is on one finger
                force = -wrench[c.rigid_contact_max:c.rigid_contact_max + n, :3]  # rows hold the force on the shape
                ok = part >= 0
                w, local = part[ok] // lay.particles_per_world, part[ok] % lay.particles_per_world
                finger = self._particle_finger[local]
                keep = finger >= 0
                np.add.at(out, (w[keep], finger[keep]), force[ok][keep])
        if c.rigid_contact_max > 0 and self.model.body_count > 0:
            n = min(int(c.rigid_contact_count.numpy()[0]), c.rigid_contact_max)
            if n > 0:
                body = self.model.shape_body.numpy()
                b0 = body[c.rigid_contact_shape0.numpy()[:n]]
                b1 = body[c.rigid_contact_shape1.numpy()[:n]]
                bpw = lay.bodies_per_world
                f0 = np.where(b0 >= 0, self._body_finger[b0 % bpw], -1)
                f1 = np.where(b1 >= 0, self._body_finger[b1 % bpw], -1)
                force0 = wrench[:n, :3]  # rows hold the force on shape 0's body
                a = (f0 >= 0) & (f1 < 0)  # spine (shape 0) against an object or the ground
                np.add.at(out, (b0[a] // bpw, f0[a]), force0[a])
                b = (f1 >= 0) & (f0 < 0)  # object or ground (shape 0) against a spine (shape 1)
                np.add.at(out, (b1[b] // bpw, f1[b]), -force0[b])
        return out

    def is_finite(self) -> bool:
        """True when every particle and body coordinate is finite."""
        return bool(np.all(self.finite_worlds()))

    def finite_worlds(self) -> np.ndarray:
        """``(W,)`` True for the worlds whose particle and body coordinates are all finite."""
        ok = np.ones(self.num_worlds, dtype=bool)
        for a, width in ((self.state_0.particle_q, 3), (self.state_0.body_q, 7)):
            if a is not None and a.shape[0] > 0:
                ok &= np.all(np.isfinite(a.numpy().reshape(self.num_worlds, -1, width)), axis=(1, 2))
        return ok

    def kinetic_energy(self) -> np.ndarray:
        """Translational kinetic energy of the FEM nodes plus the spine and object bodies, ``(W,)``, J."""
        ke = np.zeros(self.num_worlds)
        st = self.state_0
        if self.model.particle_count:
            qd = st.particle_qd.numpy().reshape(self.num_worlds, -1, 3)
            m = self.model.particle_mass.numpy().reshape(self.num_worlds, -1)
            ke += 0.5 * np.sum(m * np.sum(qd * qd, axis=-1), axis=1)
        if self.model.body_count:
            qd = st.body_qd.numpy().reshape(self.num_worlds, -1, 6)
            m = self.model.body_mass.numpy().reshape(self.num_worlds, -1)
            ke += 0.5 * np.sum(m * np.sum(qd[..., :3] ** 2, axis=-1), axis=1)
        return ke

    def settle(self, max_time: float = 1.0, tol: float = 1.0e-5, window: float = 0.02,
               kinetic_damping: bool = True) -> float:
        """Step until every fingertip moves less than ``tol`` over ``window``; returns the simulated time, s.

        See :func:`settle_worlds` (which :class:`~softact.sim.sharded.ShardedHandSim` shares).
        """
        return settle_worlds(self, max_time=max_time, tol=tol, window=window, kinetic_damping=kinetic_damping)

    def zero_velocities(self) -> None:
        """Set every particle and body velocity to zero (both state buffers)."""
        for st in (self.state_0, self.state_1):
            if st.particle_qd is not None and self.model.particle_count:
                st.particle_qd.zero_()
            if st.body_qd is not None and self.model.body_count:
                st.body_qd.zero_()


def settle_worlds(sim, max_time: float = 1.0, tol: float = 1.0e-5, window: float = 0.02,
                  kinetic_damping: bool = True) -> float:
    """Step until every fingertip moves less than ``tol`` over ``window``; returns the simulated time, s.

    With ``kinetic_damping`` (dynamic relaxation) all velocities are zeroed whenever the
    total kinetic energy passes a peak: the static equilibrium is unchanged and is reached in
    a few oscillation periods instead of many damping times. Use it only for quasi-static
    queries (it is not physical motion).

    Args:
        sim: A :class:`HandSim` or :class:`~softact.sim.sharded.ShardedHandSim` (anything with
            ``config``, ``time``, ``step``, ``fingertip_positions``, ``kinetic_energy`` and
            ``zero_velocities``).
        max_time: Give up after this much simulated time, s.
        tol: Fingertip displacement tolerance over ``window``, m.
        window: Observation window, s.
        kinetic_damping: Apply dynamic relaxation.
    """
    dt = sim.config.solver.dt
    n_win = max(1, int(round(window / dt)))
    prev_ke = 0.0
    history = [sim.fingertip_positions()]
    t0 = sim.time
    for i in range(1, int(round(max_time / dt)) + 1):
        sim.step(1)
        if kinetic_damping:
            ke = float(sim.kinetic_energy().sum())
            if ke < prev_ke:
                sim.zero_velocities()
                ke = 0.0
            prev_ke = ke
        if i % n_win == 0:
            history.append(sim.fingertip_positions())
            if np.max(np.linalg.norm(history[-1] - history[-2], axis=-1)) < tol:
                break
    return sim.time - t0
