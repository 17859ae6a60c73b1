"""Synthetic data: the human hand template generator and scripted virtual demonstrations.

- :func:`make_hand` / :func:`load_hand`: watertight right-hand template with a 21-joint skeleton.
- :func:`pose_hand`: forward kinematics + linear blend skinning.
- :func:`make_demo`: a ``softact-demo/1`` virtual demonstration of a named task.
"""

from softact.synth.hand import SMALL_HAND, TEMPLATE_HAND, HandShapeConfig, HandTemplate, load_hand, make_hand
from softact.synth.posing import pose_hand
from softact.synth.tasks import TASKS
from softact.synth.virtual_demo import make_demo

__all__ = [
    "SMALL_HAND", "TEMPLATE_HAND", "TASKS", "HandShapeConfig", "HandTemplate", "load_hand", "make_demo",
    "make_hand", "pose_hand",
]
