"""Rigid-hand grasp adaptation learned from tactile corrections (Sauser et al. 2012).

Main entry points: :class:`ReliableGMR` (GMM/GMR with reliability, projection and Eq. 7),
:func:`reliability`, :func:`contact_signature`, :class:`BlendedController`,
:func:`force_closure_lp` / :func:`ferrari_canny`, the simulator interface
:class:`GraspSimulator` with the Newton backend :class:`NewtonGraspSim` (``SolverSteel`` with soft
fingertip pads, the default) and the fast NumPy stand-in :class:`PenaltyGraspSim` (unit tests),
the friction check :func:`hold_trial`, and the learning loop :class:`GraspLab` / study
:class:`Study` with its statistical checks (:mod:`softact.rigid.grasp.stats`).
"""

from softact.rigid.grasp.controller import (
    BlendedController,
    ControllerGains,
    blend_factor,
    digit_motor_map,
)
from softact.rigid.grasp.force_closure import (
    ferrari_canny,
    force_closure_lp,
    primitive_wrenches,
)
from softact.rigid.grasp.gmr import ReliableGMR, reliability
from softact.rigid.grasp.hand import ThreeDigitHand, force_motor_map
from softact.rigid.grasp.hold import HoldResult, hold_trial
from softact.rigid.grasp.newton_sim import NewtonGraspSim, NewtonSimConfig
from softact.rigid.grasp.sensing import contact_signature, taxel_normals
from softact.rigid.grasp.sim import GraspSimulator, PenaltyGraspSim, SimConfig

__all__ = [
    "BlendedController",
    "ControllerGains",
    "GraspSimulator",
    "HoldResult",
    "NewtonGraspSim",
    "NewtonSimConfig",
    "PenaltyGraspSim",
    "ReliableGMR",
    "SimConfig",
    "ThreeDigitHand",
    "blend_factor",
    "contact_signature",
    "digit_motor_map",
    "ferrari_canny",
    "force_closure_lp",
    "force_motor_map",
    "hold_trial",
    "primitive_wrenches",
    "reliability",
    "taxel_normals",
]
