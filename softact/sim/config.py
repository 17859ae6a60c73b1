"""Configuration of the Newton/Warp soft-hand simulator (every field in SI units).

Defaults follow Table IV of the SoftAct appendix (E = 127 kPa, ν = 0.48, 1000 kg/m³, 8 spine
capsules of 10 mm, joints 0.2 N·m/rad and 0.02 N·m·s/rad, soft–rigid springs 200 N/m, 1 ms step,
friction 0.6). Values the paper does not give (finger radius, mesh cell, capsule radius, coupling
radius, solver substeps) are chosen here and documented in ``docs/simulation.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from softact.config import require

MAX_SIM_LENGTH = 0.5
"""Upper bound on the simulator's hand and scene lengths (finger and spine dimensions, mesh cell,
base radius, contact radii, object sizes), m: more than half a metre is larger than any hand, so
such a value was almost surely given in mm (the same bound as ``softact.hands.spine.MAX_HAND_LENGTH``)."""


def _require_hand_scale(cfg: object, names: tuple[str, ...]) -> None:
    """Raise ConfigError naming the first of ``names`` (length fields of ``cfg``, m) above ``MAX_SIM_LENGTH``."""
    for name in names:
        value = getattr(cfg, name)
        require(value <= MAX_SIM_LENGTH, name,
                f"must be <= {MAX_SIM_LENGTH} m (a hand-scale length in metres; mm given?), got {value}")


@dataclass(kw_only=True, frozen=True)
class MaterialConfig:
    """Stable Neo-Hookean elastomer of the soft finger body."""

    youngs_modulus: float = 127.0e3
    """Young's modulus E, Pa."""
    poisson_ratio: float = 0.48
    """Poisson's ratio ν, dimensionless, in (-1, 0.5)."""
    density: float = 1000.0
    """Mass density, kg/m³."""
    damping: float = 0.0
    """Per-tet stiffness-proportional damping coefficient passed to VBD (``k_damp``), s."""

    def __post_init__(self) -> None:
        require(self.youngs_modulus > 0, "youngs_modulus", f"must be > 0 Pa, got {self.youngs_modulus}")
        require(-1.0 < self.poisson_ratio < 0.5, "poisson_ratio", f"must be in (-1, 0.5), got {self.poisson_ratio}")
        require(self.density > 0, "density", f"must be > 0 kg/m³, got {self.density}")
        require(self.damping >= 0, "damping", f"must be >= 0 s, got {self.damping}")

    @property
    def lame_mu(self) -> float:
        """Shear modulus μ = E / (2 (1 + ν)), Pa (what SolverVBD takes as ``k_mu``)."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def lame_lambda(self) -> float:
        """First Lamé parameter λ = E ν / ((1 + ν)(1 − 2ν)), Pa (SolverVBD's ``k_lambda``)."""
        nu = self.poisson_ratio
        return self.youngs_modulus * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))


@dataclass(kw_only=True, frozen=True)
class FingerConfig:
    """Geometry, spine and coupling of one soft finger (its local frame: z = finger axis)."""

    soft_body: bool = True
    """Include the FEM body (False: the bare capsule spine, for spine-only validation)."""
    mesh: str | None = None
    """Finger body from a file instead of the built-in rounded cylinder (then ``radius`` and
    ``length`` are not used): a closed triangle surface (``.obj``, or ``.npz`` with ``vertices``
    and ``faces``) tetrahedralised on a grid of at most ``cell``, or a tet mesh (``.npz`` with
    ``vertices`` and ``tets``); finger frame in metres, base plane z = 0, axis +z (see
    :mod:`softact.sim.mesh_io`). Relative paths are tried from the working directory, then the
    repository root, e.g. ``meshes/finger_tapered.obj``."""
    radius: float = 0.008
    """Radius of the built-in rounded-cylinder soft body, m."""
    length: float = 0.088
    """Length of the built-in soft body from its base (z = 0) to the apex of its domed tip, m."""
    cell: float = 0.0053
    """Target tet-grid edge length, m (the built-in cross-section gets round(2·radius/cell) cells);
    at most ``capsule_length`` (and ``radius`` for the built-in body)."""
    num_capsules: int = 8
    """Spine capsules, the first (base) one fixed in all 6 DoF."""
    capsule_length: float = 0.010
    """Length of one spine segment (capsule end to end), m."""
    capsule_radius: float = 0.0025
    """Radius of each spine capsule, m."""
    capsule_density: float = 1000.0
    """Density of the spine capsules, kg/m³."""
    tip_offset: float = 0.008
    """Fingertip point beyond the distal end of the spine along the last capsule's axis, m."""
    joint_stiffness: float = 0.2
    """Bending stiffness of each spherical spine joint about each bending axis, N·m/rad."""
    twist_stiffness: float = 0.2
    """Stiffness of each spine joint about the finger axis (twist), N·m/rad."""
    joint_damping: float = 0.02
    """Damping of each spine joint about each axis, N·m·s/rad."""
    coupling_radius: float = 0.006
    """FEM nodes within this distance of a capsule's axis segment are tied to that capsule, m."""
    coupling_stiffness: float = 200.0
    """Stiffness of each soft–rigid spring, N/m."""
    coupling_damping: float = 0.0
    """Damping of each soft–rigid spring, N·s/m."""
    fixed_base_height: float = 0.001
    """FEM nodes with local z below this height are fixed to the hand base, m."""
    torque_limit: float = 0.05
    """Symmetric bound on every bending torque, N·m."""

    def __post_init__(self) -> None:
        for name in ("radius", "length", "cell", "capsule_length", "capsule_radius", "capsule_density",
                     "joint_stiffness", "twist_stiffness", "coupling_radius", "torque_limit", "fixed_base_height"):
            require(getattr(self, name) > 0, name, f"must be > 0 (SI units), got {getattr(self, name)}")
        for name in ("tip_offset", "joint_damping", "coupling_stiffness", "coupling_damping"):
            require(getattr(self, name) >= 0, name, f"must be >= 0 (SI units), got {getattr(self, name)}")
        require(self.mesh is None or (isinstance(self.mesh, str) and self.mesh.strip() != ""), "mesh",
                f"must be a file path or null, got {self.mesh!r}")
        _require_hand_scale(self, ("radius", "length", "cell", "capsule_length", "capsule_radius", "tip_offset",
                                   "coupling_radius", "fixed_base_height"))
        require(self.num_capsules >= 2, "num_capsules", f"must be >= 2 (one fixed, one moving), got {self.num_capsules}")
        # Coarser than a capsule, some capsule gets no FEM node to couple to (the builder would fail);
        # coarser than the radius, the built-in body is under two cells across.
        require(self.cell <= self.capsule_length, "cell",
                f"must be <= capsule_length {self.capsule_length} m (at least one layer of FEM nodes per spine "
                f"capsule), got {self.cell}")
        require(self.mesh is not None or self.cell <= self.radius, "cell",
                f"must be <= radius {self.radius} m (at least two cells across the finger), got {self.cell}")
        require(2 * self.capsule_radius <= self.capsule_length, "capsule_radius",
                f"a capsule of length {self.capsule_length} m needs radius <= {self.capsule_length / 2} m")
        require(self.capsule_radius < self.radius, "capsule_radius", "must be smaller than the finger radius (m)")
        require(self.length >= self.radius, "length", f"must be >= radius {self.radius} m, got {self.length}")
        require(self.spine_length <= self.length, "length",
                f"the soft body ({self.length} m) must enclose the spine ({self.spine_length} m)")

    @property
    def spine_length(self) -> float:
        """Length of the capsule chain, m."""
        return self.num_capsules * self.capsule_length

    @property
    def num_joints(self) -> int:
        """Actuated spine joints (all but the base)."""
        return self.num_capsules - 1

    @property
    def actuation_dim(self) -> int:
        """Two bending torques per actuated joint."""
        return 2 * self.num_joints


TILE_SOLVE_MAX_NODES = 100_000
"""Largest model (FEM nodes, all worlds) for which ``SolverConfig.tile_solve = None`` picks the tiled solve."""


@dataclass(kw_only=True, frozen=True)
class SolverConfig:
    """Time stepping, VBD iterations and contact settings."""

    dt: float = 1.0e-3
    """Control/observation time step, s."""
    substeps: int = 5
    """VBD substeps per ``dt`` (validated against the cantilever; see docs/simulation.md)."""
    iterations: int = 10
    """VBD iterations per substep."""
    particle_radius: float = 0.001
    """Contact radius of the FEM nodes, m."""
    rigid_gap: float = 0.002
    """Contact detection gap of rigid shapes, m."""
    soft_contact_ke: float = 1.0e4
    """Particle–shape contact stiffness, N/m."""
    soft_contact_kd: float = 1.0e-2
    """Particle–shape contact damping, N·s/m."""
    shape_ke: float = 1.0e4
    """Rigid shape contact stiffness, N/m."""
    shape_kd: float = 1.0e1
    """Rigid shape contact damping, N·s/m."""
    graph_capture: bool = True
    """Record one ``dt`` of kernels as a Warp graph and replay it (CPU and CUDA)."""
    tile_solve: bool | None = None
    """SolverVBD's tiled particle solve (``particle_enable_tile_solve``: one thread block per node
    sums its tets' forces and Hessians) or one thread per node (False). None (auto): tiled below
    ``TILE_SOLVE_MAX_NODES`` FEM nodes in the model, one thread per node above. Measured on an
    H200 with the 4-finger hand: tiled is 1.2-1.4x faster at 1 and 64 worlds (432-27,648 nodes),
    2.0-2.4x slower at 1024 and 4096 worlds (0.44-1.8 M nodes), and recompiles its kernels for
    every new model size (30-75 s each); see docs/performance.md."""

    def __post_init__(self) -> None:
        require(self.dt > 0, "dt", f"must be > 0 s, got {self.dt}")
        require(self.substeps >= 1, "substeps", f"must be >= 1, got {self.substeps}")
        require(self.iterations >= 1, "iterations", f"must be >= 1, got {self.iterations}")
        for name in ("particle_radius", "rigid_gap", "soft_contact_ke", "shape_ke"):
            require(getattr(self, name) > 0, name, f"must be > 0 (SI units), got {getattr(self, name)}")
        for name in ("soft_contact_kd", "shape_kd"):
            require(getattr(self, name) >= 0, name, f"must be >= 0 (SI units), got {getattr(self, name)}")
        _require_hand_scale(self, ("particle_radius", "rigid_gap"))


@dataclass(kw_only=True, frozen=True)
class ObjectConfig:
    """A free rigid object in the scene (world frame)."""

    kind: Literal["sphere", "cylinder", "box", "bulb"] = "sphere"
    """Shape: sphere, cylinder (axis along its local z), box, or bulb (a sphere on a cylinder neck)."""
    size: tuple[float, float, float] = (0.02, 0.02, 0.02)
    """Sphere: (radius, -, -); cylinder: (radius, half-height, -); box: half-extents; bulb: (bulb radius, neck radius, neck half-length), m."""
    position: tuple[float, float, float] = (0.0, 0.0, 0.02)
    """Initial position of the object's origin, m, world frame."""
    density: float = 500.0
    """Density, kg/m³."""

    def __post_init__(self) -> None:
        require(len(self.size) == 3, "size", "expected 3 values (m)")
        require(len(self.position) == 3 and all(math.isfinite(v) for v in self.position), "position",
                f"expected 3 finite values (m), got {self.position}")
        n = {"sphere": 1, "cylinder": 2, "box": 3, "bulb": 3}[self.kind]
        require(all(s > 0 for s in self.size[:n]), "size", f"the first {n} value(s) must be > 0 m for a {self.kind}, got {self.size}")
        require(all(s <= MAX_SIM_LENGTH for s in self.size), "size",
                f"must be <= {MAX_SIM_LENGTH} m each (a hand-scale length in metres; mm given?), got {self.size}")
        require(self.density > 0, "density", f"must be > 0 kg/m³, got {self.density}")


@dataclass(kw_only=True, frozen=True)
class HandSimConfig:
    """A soft hand (fingers on a circular base at a kinematic end-effector pose) plus its scene."""

    num_fingers: int = 3
    """Fingers ``N_f`` on the circular base (finger i at angle 2π i / N_f, as in ``softact.hands.spine``)."""
    base_radius: float = 0.03
    """Radius of the circle of finger bases, m."""
    finger: FingerConfig = field(default_factory=FingerConfig)
    """Finger geometry, spine and coupling."""
    material: MaterialConfig = field(default_factory=MaterialConfig)
    """Soft body material."""
    solver: SolverConfig = field(default_factory=SolverConfig)
    """Stepping and contact."""
    friction: float = 0.6
    """Coulomb friction coefficient of every shape and of particle contacts."""
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    """Gravity, m/s², world frame."""
    ee_position: tuple[float, float, float] = (0.0, 0.0, 0.2)
    """Initial end-effector position, m, world frame."""
    ee_quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    """Initial end-effector orientation as a unit quaternion (x, y, z, w), world frame."""
    ground: bool = True
    """Add a ground plane at z = 0."""
    objects: tuple[ObjectConfig, ...] = ()
    """Free rigid objects."""

    def __post_init__(self) -> None:
        require(self.num_fingers >= 1, "num_fingers", f"must be >= 1, got {self.num_fingers}")
        require(self.base_radius >= 0, "base_radius", f"must be >= 0 m, got {self.base_radius}")
        _require_hand_scale(self, ("base_radius",))
        require(self.friction >= 0, "friction", f"must be >= 0, got {self.friction}")
        require(len(self.gravity) == 3 and len(self.ee_position) == 3, "gravity/ee_position", "expected 3 values each")
        for name in ("gravity", "ee_position", "ee_quaternion"):
            require(all(math.isfinite(v) for v in getattr(self, name)), name, f"must be finite, got {getattr(self, name)}")
        require(len(self.ee_quaternion) == 4, "ee_quaternion", "expected 4 values (x, y, z, w)")
        norm = sum(q * q for q in self.ee_quaternion) ** 0.5
        require(abs(norm - 1.0) < 1e-3, "ee_quaternion", f"must be a unit quaternion (x, y, z, w), norm is {norm:.4f}")

    @property
    def actuation_dim(self) -> int:
        """Actuation values per finger ``A``."""
        return self.finger.actuation_dim
