"""Two-stage force-aware retargeting of human demonstrations onto a soft hand.

``retarget(demo, hand, config)`` runs Algorithm 1: Stage 1 (:mod:`.stage1`: loads, allocation,
workspace-aware matching) and Stage 2 (:mod:`.stage2`: contact refinement and Jacobian
tracking), returning a :class:`RetargetResult` (``softact-retarget/1``).
"""

from softact.retarget.allocation import allocate_fingers
from softact.retarget.config import RetargetConfig, Stage1Config, Stage2Config
from softact.retarget.pipeline import RetargetTimings, retarget
from softact.retarget.result import FORMAT, RetargetResult, load_result

__all__ = [
    "FORMAT",
    "RetargetConfig",
    "RetargetResult",
    "RetargetTimings",
    "Stage1Config",
    "Stage2Config",
    "allocate_fingers",
    "load_result",
    "retarget",
]
