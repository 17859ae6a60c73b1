"""Build the soft hand (tet fingers with capsule spines) and its scene into a Newton ``ModelBuilder``.

One *world* holds one hand, its ground plane and objects. :class:`HandSimBuilder` builds that world
once and replicates it ``num_worlds`` times (independent worlds in one model, for batched runs),
then :meth:`HandSimBuilder.finalize` returns a :class:`~softact.sim.simulator.HandSim`.

Per finger (local frame: x = inward-flexion axis, y = radial outward, z = finger axis, exactly as
in :mod:`softact.hands.spine`):

- Soft body: :func:`~softact.sim.mesh.rounded_cylinder_mesh`, stable Neo-Hookean tets with the
  true Lamé parameters (SolverVBD's convention), node masses lumped from tet volumes. Nodes below
  ``fixed_base_height`` get mass 0 and lose the ACTIVE flag: they are moved with the EE pose.
- Spine: ``num_capsules`` capsule links; the base link is kinematic (all 6 DoF prescribed by the
  EE pose); each other link hangs from its parent by a D6 joint with three angular axes (local x,
  z, y in that order) whose drive has ``target_ke`` = joint stiffness (twist stiffness about z)
  and ``target_kd`` = joint damping. D6 coordinates compose as Rx · Rz · Ry: at zero twist that
  is Rx · Ry, the quasi-static spine model's x-then-rotated-y bend, and the decomposition's
  singularity sits at a twist of ±90°, which the twist spring keeps away (with Rx · Ry · Rz it
  sat at a y bend of ±90°, which diagonal commands reach).
- Actuation: a bending torque τ on axis a enters as the drive target ``θ* = τ / k`` — the drive
  force −k(θ − τ/k) − c θ̇ equals τ − kθ − c θ̇, a torque τ on a linear spring, but solved
  implicitly by VBD (feeding τ through ``joint_f`` is explicit and made the light chain chaotic).
- Coupling: every FEM node within ``coupling_radius`` of a capsule's axis segment is tied to the
  nearest such capsule by a spring of ``coupling_stiffness`` (``add_attachment_particle_body``).
- Collisions: the spine shapes of finger k are in collision group −(k+1) (they collide with other
  fingers' spines and with objects, never with each other) and have no particle collision (the
  spine never touches its own soft body); FEM nodes collide with objects and the ground; there
  is no particle self-contact. Objects and the ground are in group 1.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from softact.errors import ConfigError, InputError
from softact.sim.config import FingerConfig, HandSimConfig, MaterialConfig, ObjectConfig
from softact.sim.mesh import TetMesh, rounded_cylinder_mesh

log = logging.getLogger(__name__)

D6_BEND_COORDS = (0, 2)
"""Positions of the x and y bending coordinates among a spine joint's three D6 coordinates (x, twist, y)."""


def finger_frames(num_fingers: int, base_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Finger base positions ``(N_f, 3)`` (m) and frames ``(N_f, 3, 3)`` (columns x, y, z) in the EE frame.

    Identical to :class:`softact.hands.spine.QuasiStaticSpineHand`: finger i at angle 2π i / N_f.
    """
    phi = 2.0 * np.pi * np.arange(num_fingers) / num_fingers
    base = np.stack([base_radius * np.cos(phi), base_radius * np.sin(phi), np.zeros_like(phi)], axis=-1)
    frames = np.zeros((num_fingers, 3, 3))
    frames[:, :, 0] = np.stack([np.sin(phi), -np.cos(phi), np.zeros_like(phi)], axis=-1)
    frames[:, :, 1] = np.stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)], axis=-1)
    frames[:, 2, 2] = 1.0
    return base, frames


def quat_xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices from quaternions ``(..., 4)`` in (x, y, z, w) order → ``(..., 3, 3)``."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    ).reshape(*q.shape[:-1], 3, 3)


def matrix_to_quat_xyzw(r: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) from rotation matrices ``(..., 3, 3)`` (Shepperd's method)."""
    r = np.asarray(r, dtype=float)
    flat = r.reshape(-1, 3, 3)
    out = np.empty((len(flat), 4))
    for n, m in enumerate(flat):
        tr = np.trace(m)
        if tr > 0:
            s = 2.0 * math.sqrt(tr + 1.0)
            out[n] = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s]
        else:
            i = int(np.argmax(np.diag(m)))
            j, k = (i + 1) % 3, (i + 2) % 3
            s = 2.0 * math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
            q = np.empty(4)
            q[i] = 0.25 * s
            q[j] = (m[j, i] + m[i, j]) / s
            q[k] = (m[k, i] + m[i, k]) / s
            q[3] = (m[k, j] - m[j, k]) / s
            out[n] = q
    return out.reshape(*r.shape[:-2], 4)


@dataclass(frozen=True)
class WorldLayout:
    """Indices of one world's entities, relative to the start of that world's block.

    Attributes:
        particles_per_world, bodies_per_world: Strides between worlds.
        finger_particles: ``(N_f, P)`` FEM node indices of each finger.
        fixed_particles: ``(F,)`` indices of the fixed base nodes (all fingers).
        fixed_local: ``(F, 3)`` rest positions of those nodes in the EE frame, m.
        spine_bodies: ``(N_f, num_capsules)`` body indices, base capsule first.
        base_local: ``(N_f, 4, 4)`` pose of each base capsule in the EE frame.
        object_bodies: ``(num_objects,)`` body indices.
        joint_target_index: ``(N_f, num_joints, 2)`` indices into ``control.joint_target_q`` of
            the x and y bending coordinates (world-0 values; add ``world * coords_per_world``).
        coords_per_world: Stride of ``joint_target_q`` between worlds.
        tip_point: Fingertip in the last capsule's body frame, m.
        mesh: The finger's tet mesh in its local frame.
    """

    particles_per_world: int
    bodies_per_world: int
    finger_particles: np.ndarray
    fixed_particles: np.ndarray
    fixed_local: np.ndarray
    spine_bodies: np.ndarray
    base_local: np.ndarray
    object_bodies: np.ndarray
    joint_target_index: np.ndarray
    coords_per_world: int
    tip_point: np.ndarray
    mesh: TetMesh


def _transform(pos: np.ndarray, rot: np.ndarray):  # -> wp.transform
    import warp as wp

    q = matrix_to_quat_xyzw(rot)
    return wp.transform(wp.vec3(*map(float, pos)), wp.quat(*map(float, q)))


def _coupling(mesh: TetMesh, fc: FingerConfig, free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each free node within ``coupling_radius`` of a capsule axis: (node, capsule) pairs."""
    z = mesh.vertices[:, 2]
    r_xy = np.linalg.norm(mesh.vertices[:, :2], axis=1)
    dists = np.empty((len(z), fc.num_capsules))
    for j in range(fc.num_capsules):
        z0 = j * fc.capsule_length + fc.capsule_radius
        z1 = (j + 1) * fc.capsule_length - fc.capsule_radius
        dz = np.maximum(0.0, np.maximum(z0 - z, z - z1))
        dists[:, j] = np.hypot(r_xy, dz)
    nearest = np.argmin(dists, axis=1)
    close = (dists[np.arange(len(z)), nearest] <= fc.coupling_radius) & free
    # The base capsule is kinematic: coupling its nodes adds nothing over fixing them, keep it anyway
    # (it is the paper's distributed coupling), but never tie a fixed node.
    nodes = np.nonzero(close)[0]
    return nodes, nearest[nodes]


def add_hand(builder, cfg: HandSimConfig) -> WorldLayout:  # builder: newton.ModelBuilder
    """Add one hand (and the scene's objects) to ``builder``; returns the world-relative layout.

    The caller must have started a fresh world builder (one world = one call).

    Raises:
        ConfigError: A finger whose FEM body fixes no node or leaves a spine capsule uncoupled.
        InputError: An unusable finger mesh file.
    """
    fc = cfg.finger
    mat = cfg.material
    sc = cfg.solver
    # Mesh and coupling first: a bad finger fails before Warp and Newton start.
    mesh = finger_mesh(fc)
    masses = mesh.node_masses(mat.density)
    fixed_mask = mesh.vertices[:, 2] < fc.fixed_base_height
    if fc.soft_body and not fixed_mask.any():
        raise ConfigError(f"finger.fixed_base_height={fc.fixed_base_height} m fixes no FEM node (lowest node at z=0)")
    nodes_c, caps_c = _coupling(mesh, fc, ~fixed_mask)
    if fc.soft_body:
        loose = sorted(set(range(1, fc.num_capsules)) - set(caps_c.tolist()))
        if loose:
            raise ConfigError(f"finger: spine capsule(s) {loose} have no FEM node within coupling_radius="
                              f"{fc.coupling_radius} m (mesh {fc.mesh or 'built-in'}, cell {fc.cell} m); "
                              "use a smaller finger.cell or a larger finger.coupling_radius")

    import newton
    import warp as wp

    base_pos, frames = finger_frames(cfg.num_fingers, cfg.base_radius)
    ee_r = quat_xyzw_to_matrix(np.array(cfg.ee_quaternion))
    ee_p = np.array(cfg.ee_position, dtype=float)

    spine_cfg = newton.ModelBuilder.ShapeConfig(
        density=fc.capsule_density, mu=cfg.friction, ke=sc.shape_ke, kd=sc.shape_kd,
        gap=sc.rigid_gap, has_particle_collision=False,
    )
    finger_particles, fixed_particles, fixed_local, spine_bodies, base_local, jt_index = [], [], [], [], [], []
    half = fc.capsule_length / 2.0
    for k in range(cfg.num_fingers):
        r_f = ee_r @ frames[k]  # finger frame in world
        p_f = ee_p + ee_r @ base_pos[k]
        start = add_tet_body(builder, p_f + mesh.vertices @ r_f.T, mesh.tets, masses, fixed_mask, mat,
                             sc.particle_radius)
        idx = start + np.arange(len(mesh.vertices))
        finger_particles.append(idx)
        fixed_particles.append(idx[fixed_mask])
        fixed_local.append(base_pos[k] + mesh.vertices[fixed_mask] @ frames[k].T)

        cfg_k = spine_cfg.copy()
        cfg_k.collision_group = -(k + 1)
        bodies, joints = [], []
        for j in range(fc.num_capsules):
            centre_local = np.array([0.0, 0.0, (j + 0.5) * fc.capsule_length])
            body = builder.add_link(xform=_transform(p_f + r_f @ centre_local, r_f), is_kinematic=(j == 0),
                                    label=f"finger{k}_capsule{j}")
            builder.add_shape_capsule(body, radius=fc.capsule_radius, half_height=half - fc.capsule_radius,
                                      cfg=cfg_k)
            if j == 0:
                joints.append(builder.add_joint_free(body))
            else:
                # Axis order x, z (twist), y: the D6 coordinates compose as Rx · Rz · Ry, whose gimbal lock
                # is at a twist of ±90° (held near 0 by the twist spring), not at a y bend of ±90° as
                # with Rx · Ry · Rz (diagonal bends past 90° per joint went non-finite there).
                axes = [
                    newton.ModelBuilder.JointDofConfig(axis=ax, target_ke=ke, target_kd=fc.joint_damping)
                    for ax, ke in (((1.0, 0.0, 0.0), fc.joint_stiffness), ((0.0, 0.0, 1.0), fc.twist_stiffness),
                                   ((0.0, 1.0, 0.0), fc.joint_stiffness))
                ]
                joints.append(builder.add_joint_d6(
                    bodies[-1], body, angular_axes=axes,
                    parent_xform=wp.transform(wp.vec3(0.0, 0.0, half), wp.quat_identity()),
                    child_xform=wp.transform(wp.vec3(0.0, 0.0, -half), wp.quat_identity()),
                    label=f"finger{k}_joint{j}",
                ))
            bodies.append(body)
        builder.add_articulation(joints, label=f"finger{k}")
        jt_index.append([[_coord_start(builder, jj) + a for a in D6_BEND_COORDS] for jj in joints[1:]])
        spine_bodies.append(bodies)
        t_base = np.eye(4)
        t_base[:3, :3] = frames[k]
        t_base[:3, 3] = base_pos[k] + frames[k] @ np.array([0.0, 0.0, half])
        base_local.append(t_base)
        for node, cap in zip(nodes_c, caps_c):
            centre_local = np.array([0.0, 0.0, (cap + 0.5) * fc.capsule_length])
            builder.add_attachment_particle_body(
                int(start + node), bodies[cap], body_point=wp.vec3(*map(float, mesh.vertices[node] - centre_local)),
                stiffness=fc.coupling_stiffness, damping=fc.coupling_damping,
            )

    obj_bodies = [add_object(builder, o, cfg) for o in cfg.objects]
    if cfg.ground:
        builder.add_ground_plane(cfg=newton.ModelBuilder.ShapeConfig(mu=cfg.friction, ke=sc.shape_ke, kd=sc.shape_kd,
                                                                     gap=sc.rigid_gap))
    log.debug("hand: %d fingers x (%d nodes, %d tets, %d couplings)", cfg.num_fingers, len(mesh.vertices),
              len(mesh.tets), len(nodes_c))
    return WorldLayout(
        particles_per_world=len(builder.particle_q),
        bodies_per_world=builder.body_count,
        finger_particles=np.array(finger_particles, dtype=np.int64).reshape(cfg.num_fingers, -1),
        fixed_particles=np.concatenate(fixed_particles).astype(np.int64),
        fixed_local=np.concatenate(fixed_local).reshape(-1, 3),
        spine_bodies=np.array(spine_bodies),
        base_local=np.array(base_local),
        object_bodies=np.array(obj_bodies, dtype=np.int64),
        joint_target_index=np.array(jt_index, dtype=np.int64),
        coords_per_world=len(builder.joint_q),
        tip_point=np.array([0.0, 0.0, half + fc.tip_offset]),
        mesh=mesh,
    )


def finger_mesh(fc: FingerConfig) -> TetMesh:
    """The finger's tet mesh in its local frame: from ``fc.mesh`` or the built-in rounded cylinder.

    Raises:
        InputError: The mesh file is unusable (see :func:`~softact.sim.mesh_io.load_finger_mesh`) or
            its soft body would not enclose the spine (shorter than ``fc.spine_length``).
    """
    if not fc.soft_body:
        return TetMesh(np.zeros((0, 3)), np.zeros((0, 4), dtype=np.int64))
    if fc.mesh is None:
        return rounded_cylinder_mesh(fc.radius, fc.length, fc.cell)
    from softact.sim.mesh_io import load_finger_mesh

    mesh = load_finger_mesh(fc.mesh, fc.cell)
    top = float(mesh.vertices[:, 2].max())
    if top < fc.spine_length:
        raise InputError(f"finger.mesh {fc.mesh}: the soft body ends at z = {top:.4f} m, short of the "
                         f"{fc.spine_length:.4f} m spine")
    return mesh


def add_tet_body(builder, vertices: np.ndarray, tets: np.ndarray, masses: np.ndarray, fixed: np.ndarray,
                 material: MaterialConfig, particle_radius: float) -> int:
    """Add a Neo-Hookean tet body: one particle per node, fixed nodes with mass 0 and not ACTIVE.

    Args:
        builder: A ``newton.ModelBuilder``.
        vertices: ``(V, 3)`` node positions, m, world frame.
        tets: ``(T, 4)`` node indices, positively oriented.
        masses: ``(V,)`` lumped node masses, kg.
        fixed: ``(V,)`` bool, nodes held in place (moved only kinematically).
        material: Lamé parameters (true values: SolverVBD maps them itself) and damping.
        particle_radius: Contact radius of each node, m.

    Returns:
        Index of the first particle added.
    """
    import newton
    import warp as wp

    start = len(builder.particle_q)
    active = int(newton.ParticleFlags.ACTIVE)
    for v, m, fx in zip(vertices, masses, fixed):
        builder.add_particle(wp.vec3(*map(float, v)), wp.vec3(0.0, 0.0, 0.0), 0.0 if fx else float(m),
                             radius=particle_radius, flags=0 if fx else active)
    for t in tets:
        builder.add_tetrahedron(*(int(start + i) for i in t), k_mu=material.lame_mu, k_lambda=material.lame_lambda,
                                k_damp=material.damping)
    return start


def _coord_start(builder, joint: int) -> int:
    return int(builder.joint_q_start[joint])


def add_object(builder, obj: ObjectConfig, cfg: HandSimConfig) -> int:
    """Add one free rigid object (sphere, cylinder, box or bulb) to ``builder``; returns its body."""
    import newton
    import warp as wp

    sc = cfg.solver
    shape_cfg = newton.ModelBuilder.ShapeConfig(density=obj.density, mu=cfg.friction, ke=sc.shape_ke, kd=sc.shape_kd,
                                                gap=sc.rigid_gap, collision_group=1)
    body = builder.add_body(xform=wp.transform(wp.vec3(*map(float, obj.position)), wp.quat_identity()),
                            label=f"object_{obj.kind}")
    a, b, c = obj.size
    if obj.kind == "sphere":
        builder.add_shape_sphere(body, radius=a, cfg=shape_cfg)
    elif obj.kind == "cylinder":
        builder.add_shape_cylinder(body, radius=a, half_height=b, cfg=shape_cfg)
    elif obj.kind == "box":
        builder.add_shape_box(body, hx=a, hy=b, hz=c, cfg=shape_cfg)
    else:  # bulb: a sphere of radius a on a neck cylinder (radius b, half-length c) below it
        builder.add_shape_sphere(body, radius=a, cfg=shape_cfg)
        builder.add_shape_cylinder(body, xform=wp.transform(wp.vec3(0.0, 0.0, -(a + c) * 0.9), wp.quat_identity()),
                                   radius=b, half_height=c, cfg=shape_cfg)
    return body
