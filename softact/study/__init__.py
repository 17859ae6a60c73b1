"""The SoftAct study in simulation: retargeting methods compared on the same demos (issue 7).

:mod:`.methods` names every compared method (SoftAct, its two ablations, kinematic retargeting
and a learned keypoint→actuation regressor, :mod:`.learned`); :mod:`.compare` replays each
method's trajectory open loop on a randomised hand and tabulates fingertip tracking error;
:mod:`.contact` is the quasi-static pad contact model, :mod:`.hold` the hold and task-success test, :mod:`.forces` the
contact-force error against the demonstration, :mod:`.fem` the open-loop replay in the Newton FEM
simulator, and :mod:`.pipeline` (with :mod:`.stages` and :mod:`.report`) the resumable
``softact pipeline`` study from demos to trained, evaluated diffusion policies and ``results.md``.
Import :mod:`.pipeline` directly (it pulls in torch).
"""

from softact.study.compare import CompareConfig, compare_methods
from softact.study.contact import (
    ContactConfig,
    fingertip_contacts,
    task_scene,
)
from softact.study.hold import evaluate_grasp, wrench_margin
from softact.study.learned import KeypointRegressor
from softact.study.methods import METHODS, run_method

__all__ = [
    "METHODS",
    "CompareConfig",
    "ContactConfig",
    "KeypointRegressor",
    "compare_methods",
    "evaluate_grasp",
    "fingertip_contacts",
    "run_method",
    "task_scene",
    "wrench_margin",
]
