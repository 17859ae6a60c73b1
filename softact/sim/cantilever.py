"""Cantilever validation of the FEM finger material and solver settings.

A box beam along +x, clamped at ``x = 0`` (those nodes fixed), sags under gravity (−z). Its
static tip deflection is compared with Euler–Bernoulli for a uniformly loaded cantilever:
``δ = q L⁴ / (8 E I)`` with ``q = ρ g W H`` (N/m) and ``I = W H³ / 12`` (m⁴).

The beam is stepped with the simulator's own ``dt``/substeps/iterations (so the check validates
the settings the hand uses) under kinetic damping (dynamic relaxation: velocities are zeroed at
every kinetic-energy peak), which leaves the static answer unchanged, until the tip stops moving. Linear tets at ν = 0.48 lock volumetrically,
so the simulated deflection converges to the beam value from below as the cell shrinks.
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass

import numpy as np

from softact.errors import InputError
from softact.sim.config import MaterialConfig, SolverConfig
from softact.sim.mesh import box_mesh

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class CantileverResult:
    """Outcome of one cantilever run (SI units)."""

    length: float
    """Beam length L, m."""
    width: float
    """Beam width W (y), m."""
    height: float
    """Beam height H (z, the bending direction), m."""
    cell: float
    """Requested cell size, m."""
    cells: tuple[int, int, int]
    """Cells along x, y, z."""
    num_nodes: int
    """FEM nodes."""
    num_tets: int
    """Tetrahedra."""
    mass: float
    """Total mass from the lumped node masses (fixed nodes included), kg."""
    tip_deflection: float
    """Simulated static downward deflection of the tip-face centroid, m."""
    euler_bernoulli: float
    """qL⁴/(8EI), m."""
    ratio: float
    """tip_deflection / euler_bernoulli."""
    simulated_time: float
    """Simulated time until settled, s."""
    settled: bool
    """Whether the tip speed fell below the tolerance before ``max_duration``."""
    substeps: int
    """VBD substeps per dt."""
    iterations: int
    """VBD iterations per substep."""
    dt: float
    """Step, s."""

    def to_dict(self) -> dict:
        """JSON-serialisable dict."""
        d = asdict(self)
        d["cells"] = list(self.cells)
        return d


def euler_bernoulli_tip(length: float, width: float, height: float, material: MaterialConfig, g: float = 9.81) -> float:
    """Tip deflection ``q L⁴ / (8 E I)`` of a cantilever under its own weight, m."""
    q = material.density * g * width * height
    inertia = width * height**3 / 12.0
    return q * length**4 / (8.0 * material.youngs_modulus * inertia)


def simulate_cantilever(
    length: float,
    width: float,
    height: float,
    cell: float,
    *,
    material: MaterialConfig | None = None,
    solver: SolverConfig | None = None,
    kinetic_damping: bool = True,
    max_duration: float = 2.0,
    settle_speed: float = 1.0e-4,
    device: str | None = None,
    g: float = 9.81,
) -> CantileverResult:
    """Simulate the clamped beam until its tip settles and compare with Euler–Bernoulli.

    Args:
        length, width, height: Beam size L × W × H, m.
        cell: Target cell edge, m (cells per axis = max(1, round(size / cell))).
        material: Elastomer; default Table IV values (its VBD ``damping`` is used as given).
        solver: dt, substeps, iterations; default :class:`SolverConfig()` (the hand's settings).
        kinetic_damping: Dynamic relaxation: zero every node velocity whenever the kinetic energy
            passes a peak, so the beam settles on its static shape within a few periods (VBD's
            strain-rate damping needs so many iterations to converge that it softens the beam).
        max_duration: Give up settling after this much simulated time, s.
        settle_speed: Settled when the tip's mean speed over the last 50 ms falls below this, m/s.
        device: Warp device ("cpu", "cuda:0"), default Warp's default.
        g: Gravitational acceleration, m/s².

    Raises:
        InputError: A non-positive size or cell, or a cell larger than the beam.
    """
    import newton
    import warp as wp

    from softact.sim.builder import add_tet_body

    for name, v in (("length", length), ("width", width), ("height", height), ("cell", cell)):
        if not (v > 0 and math.isfinite(v)):
            raise InputError(f"--{name}: expected a positive length in metres, got {v}")
    if cell > length:
        raise InputError(f"--cell: {cell} m is longer than the beam ({length} m)")
    material = material or MaterialConfig()
    solver = solver or SolverConfig()
    cells = tuple(max(1, int(round(s / cell))) for s in (length, width, height))
    mesh = box_mesh((length, width, height), cells)
    fixed = mesh.vertices[:, 0] < 1e-9
    masses = mesh.node_masses(material.density)
    z0 = 0.0  # keep coordinates small: float32 resolves ~1e-8 m near the origin, ~1e-7 m at 1 m
    builder = newton.ModelBuilder(gravity=(0.0, 0.0, -g))
    add_tet_body(builder, mesh.vertices + np.array([0.0, 0.0, z0]), mesh.tets, masses, fixed, material,
                 solver.particle_radius)
    builder.color()
    model = builder.finalize(device=device)
    vbd = newton.solvers.SolverVBD(model, iterations=solver.iterations)
    s0, s1 = model.state(), model.state()
    control = model.control()
    tip = np.nonzero(np.abs(mesh.vertices[:, 0] - length) < 1e-9)[0]
    h = solver.dt / solver.substeps

    def run_dt() -> None:
        nonlocal s0, s1
        for _ in range(solver.substeps):
            s0.clear_forces()
            vbd.step(s0, s1, control, None, h)
            s0, s1 = s1, s0
        if solver.substeps % 2 == 1:
            s1.assign(s0)
            s0, s1 = s1, s0

    graph = None
    if solver.graph_capture:
        with wp.ScopedCapture(device=model.device) as cap:
            run_dt()
        graph = cap.graph
    steps_max = int(round(max_duration / solver.dt))
    masses_wp = model.particle_mass.numpy()
    settled, prev_ke, t_steps = False, 0.0, 0
    window = max(1, int(round(0.05 / solver.dt)))
    history: list[float] = []
    for t_steps in range(1, steps_max + 1):
        if graph is not None:
            wp.capture_launch(graph)
        else:
            run_dt()
        qd = s0.particle_qd.numpy()
        ke = 0.5 * float(np.sum(masses_wp * np.sum(qd * qd, axis=1)))
        if kinetic_damping and ke < prev_ke:
            # Past a kinetic-energy peak: remove all motion (dynamic relaxation to the static state).
            s0.particle_qd.zero_()
            ke = 0.0
        prev_ke = ke
        history.append(float(s0.particle_q.numpy()[tip, 2].mean()))
        if len(history) > window and abs(history[-1] - history[-1 - window]) < settle_speed * window * solver.dt:
            settled = True
            break
    q = s0.particle_q.numpy()
    if not np.all(np.isfinite(q)):
        raise RuntimeError("cantilever simulation produced NaN; reduce dt or increase substeps")
    delta = float(z0 - q[tip, 2].mean())
    eb = euler_bernoulli_tip(length, width, height, material, g)
    result = CantileverResult(
        length=length, width=width, height=height, cell=cell, cells=cells, num_nodes=len(mesh.vertices),
        num_tets=len(mesh.tets), mass=float(masses.sum()), tip_deflection=delta, euler_bernoulli=eb,
        ratio=delta / eb, simulated_time=t_steps * solver.dt, settled=settled, substeps=solver.substeps,
        iterations=solver.iterations, dt=solver.dt,
    )
    log.info("cantilever %s cells: tip %.3f mm vs EB %.3f mm (ratio %.3f)", cells, delta * 1e3, eb * 1e3, delta / eb)
    return result
