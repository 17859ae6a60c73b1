"""The SoftAct study in simulation: retargeting methods compared on the same demos (issue 7).

:mod:`.methods` names every compared method (SoftAct, its two ablations, kinematic retargeting
and a learned keypoint→actuation regressor, :mod:`.learned`); :mod:`.compare` replays each
method's trajectory open loop on a randomised hand and tabulates fingertip tracking error.
"""

from softact.study.compare import CompareConfig, compare_methods
from softact.study.learned import KeypointRegressor
from softact.study.methods import METHODS, run_method

__all__ = ["METHODS", "CompareConfig", "KeypointRegressor", "compare_methods", "run_method"]
