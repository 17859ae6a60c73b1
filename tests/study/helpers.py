"""Small generated inputs shared by the study tests."""

from __future__ import annotations

import numpy as np

from softact.study.contact import LOAD_CARRIED, TaskScene


def carried_scene(obj: object, positions: np.ndarray) -> TaskScene:
    """A scene carrying ``obj`` along ``positions (T, 3)`` m, unrotated, with no external wrench, 60 fps."""
    t = len(positions)
    pose = np.concatenate([positions, np.tile([1.0, 0, 0, 0], (t, 1))], axis=1)
    return TaskScene(task="test", obj=obj, fps=60.0, object_pose=pose, load=np.full(t, LOAD_CARRIED),
                     wrench=np.zeros((t, 6)), axis=np.tile([0, 0, 1.0], (t, 1)), end_frame=t - 1)
