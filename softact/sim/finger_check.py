"""Static checks of one simulated finger: torque-driven bend and sag under its own weight.

These are the two load paths the hand sees: bending torques enter through the spine joints, and
gravity (or contact) loads the soft body directly. VBD converges differently for the two (a
loading through the spine is converged at fewer substeps than a body force on the soft nodes), so
solver settings (``substeps`` × ``iterations``) and meshes are checked with both:

- **bend**: gravity off, τx = ``bend_torque`` on every joint; the settled fingertip displacement
  from the relaxed finger, and its ratio to the quasi-static spine model
  (:class:`softact.hands.spine.QuasiStaticSpineHand`, the bare spine with the same joints), which
  measures how much the soft body stiffens the finger;
- **sag**: the finger horizontal (EE rotated 90° about x), gravity on, no torque; the settled
  fingertip's drop below the straight rest position.

Both use :class:`~softact.sim.hand_model.SimSoftHand`'s settling (kinetic damping, reduced joint
damping), which leaves the static answers unchanged.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import asdict, dataclass

import numpy as np

from softact.errors import InputError
from softact.sim.config import FingerConfig, HandSimConfig, SolverConfig

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FingerCheckResult:
    """Outcome of :func:`check_finger` (SI units)."""

    cell: float
    """Requested mesh cell, m."""
    mesh: str | None
    """Finger mesh file (``None``: the built-in rounded cylinder)."""
    num_nodes: int
    """FEM nodes of the finger."""
    num_tets: int
    """Tetrahedra of the finger."""
    soft_mass: float
    """Mass of the soft body, kg."""
    substeps: int
    """VBD substeps per dt."""
    iterations: int
    """VBD iterations per substep."""
    dt: float
    """Step, s."""
    bend_torque: float
    """τx applied on every joint for the bend check, N·m."""
    bend: float
    """Settled fingertip displacement under the bend torque (gravity off), m."""
    bend_quasi_static: float
    """The bare quasi-static spine's fingertip displacement for the same torque, m."""
    bend_ratio: float
    """bend / bend_quasi_static (< 1: the soft body stiffens the finger)."""
    sag: float
    """Settled drop of the horizontal finger's tip under its own weight, m."""
    settle_time_bend: float
    """Simulated settling time of the bend check, s."""
    settle_time_sag: float
    """Simulated settling time of the sag check, s."""

    def to_dict(self) -> dict:
        """JSON-serialisable dict."""
        return asdict(self)


def check_finger(
    finger: FingerConfig | None = None,
    solver: SolverConfig | None = None,
    *,
    bend_torque: float = 0.01,
    g: float = 9.81,
    settle_time: float = 1.5,
    settle_tol: float = 1.0e-6,
    device: str | None = None,
) -> FingerCheckResult:
    """Run the bend and sag checks of one finger (see the module docstring).

    Args:
        finger: Finger geometry, spine and mesh; default :class:`FingerConfig()`.
        solver: dt, substeps, iterations; default :class:`SolverConfig()`.
        bend_torque: τx on every joint for the bend check, N·m (non-zero; above
            ``finger.torque_limit`` the limit is raised to it for this check, so the simulated and
            quasi-static spines bend under the same torque).
        g: Gravitational acceleration of the sag check, m/s².
        settle_time: Longest simulated settling time per check, s.
        settle_tol: Fingertip motion over 20 ms below which a check has settled, m.
        device: Warp device ("cpu", "cuda:0"); default Warp's default.

    Raises:
        InputError: A zero or non-finite ``bend_torque``.
    """
    from softact.hands.spine import QuasiStaticSpineHand, SpineHandConfig
    from softact.sim.hand_model import SimSoftHand

    if not (np.isfinite(bend_torque) and bend_torque != 0):
        raise InputError(f"bend_torque: expected a non-zero finite torque, N·m, got {bend_torque}")
    finger = finger or FingerConfig()
    if abs(bend_torque) > finger.torque_limit:
        # The simulator clips every torque to the limit, the quasi-static spine does not: raise the
        # limit so both bend under the requested torque (as calibrate.fit_joint_stiffness does).
        log.info("bend_torque %g N·m is above finger.torque_limit %g N·m: the limit is raised to it for this check",
                 bend_torque, finger.torque_limit)
        finger = dataclasses.replace(finger, torque_limit=float(abs(bend_torque)))
    solver = solver or SolverConfig()
    # The finger at the origin: float32 positions resolve ~7 nm there (~24 nm at the default EE
    # height of 0.2 m), against a gravity increment of g h²/2 = 12 nm per substep at 20 substeps.
    base = HandSimConfig(num_fingers=1, base_radius=0.0, finger=finger, solver=solver, ground=False,
                         ee_position=(0.0, 0.0, 0.0))
    a_dim = finger.actuation_dim
    tau = np.zeros((2, 1, a_dim))
    tau[1, 0, 0::2] = bend_torque
    bender = SimSoftHand(dataclasses.replace(base, gravity=(0.0, 0.0, 0.0)), device=device, max_worlds=2,
                         settle_time=settle_time, settle_tol=settle_tol, warm_start=False)
    tips = bender.fingertip_positions(tau)[:, 0]
    bend = float(np.linalg.norm(tips[1] - tips[0]))
    t_bend = bender.last_settle_times[-1]
    qs = QuasiStaticSpineHand(SpineHandConfig(num_fingers=1, base_radius=0.0, num_capsules=finger.num_capsules,
                                              capsule_length=finger.capsule_length, tip_offset=finger.tip_offset,
                                              joint_stiffness=finger.joint_stiffness,
                                              torque_limit=finger.torque_limit))
    bend_qs = float(np.linalg.norm(qs.fingertip_positions(tau[1]) - qs.fingertip_positions(tau[0])))

    # Horizontal finger: EE rotated 90° about x, so the finger axis (EE z) points along world −y
    # and gravity (world −z) acts across it.
    s = float(np.sqrt(0.5))
    sagger = SimSoftHand(dataclasses.replace(base, gravity=(0.0, 0.0, -g), ee_quaternion=(s, 0.0, 0.0, s)),
                         device=device, max_worlds=1, settle_time=settle_time, settle_tol=settle_tol,
                         warm_start=False)
    tip = sagger.fingertip_positions(tau[:1])[0, 0]  # EE frame
    rest = np.array([0.0, 0.0, finger.spine_length + finger.tip_offset])
    down_in_ee = np.array([0.0, -1.0, 0.0])  # world −z expressed in the rotated EE frame
    sag = float((tip - rest) @ down_in_ee)
    t_sag = sagger.last_settle_times[-1]

    sim = sagger.simulator(1)
    mesh = sim.layout.mesh
    result = FingerCheckResult(
        cell=finger.cell, mesh=finger.mesh, num_nodes=len(mesh.vertices), num_tets=len(mesh.tets),
        soft_mass=float(mesh.node_masses(sagger.config.material.density).sum()), substeps=solver.substeps,
        iterations=solver.iterations, dt=solver.dt, bend_torque=bend_torque, bend=bend, bend_quasi_static=bend_qs,
        bend_ratio=bend / bend_qs, sag=sag, settle_time_bend=t_bend, settle_time_sag=t_sag,
    )
    log.info("finger %d nodes / %d tets, %dx%d: bend %.3f mm (%.3f of quasi-static), sag %.3f mm",
             result.num_nodes, result.num_tets, solver.substeps, solver.iterations, bend * 1e3, result.bend_ratio,
             sag * 1e3)
    return result
