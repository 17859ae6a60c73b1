"""Checks of the demos shipped in demos/ (made by ``softact make-demo``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from softact.demo import load_demo
from softact.synth.contacts import GRAVITY
from softact.synth.tasks import task_spec

DEMOS = Path(__file__).resolve().parents[2] / "demos"
NAMES = ("power_grasp_cylinder", "tripod_pinch_sphere", "bulb_twist", "box_reorient")


@pytest.mark.parametrize("name", NAMES)
def test_shipped_demo(name):
    """Each shipped demo validates, is 2–5 s at ≥30 fps, < 8 MB, and balances weight on the hold."""
    path = DEMOS / f"{name}.npz"
    assert path.stat().st_size < 8e6
    demo = load_demo(path)
    assert demo.task == name and demo.fps >= 30 and 2.0 <= demo.duration <= 5.0
    assert 2000 <= demo.num_vertices <= 6000
    m = float(demo.extras["object_mass"])
    phase = np.asarray(demo.extras["phase"])
    hold = np.flatnonzero(phase == str(demo.extras["phase_names"]).split(",").index("hold"))
    for t in hold[::10]:
        pts, f_hand = demo.contacts_at(t)
        f_obj = -f_hand.astype(np.float64)
        assert np.linalg.norm(f_obj.sum(axis=0) + m * GRAVITY) < 0.02 * m * 9.81
        torque = np.cross(pts - demo.object_pose[t, :3], f_obj).sum(axis=0)
        assert np.linalg.norm(torque) < 0.02 * m * 9.81 * 0.05
        fingers = demo.vertex_finger[np.asarray(demo.extras["contact_vertex"])[demo.contact_frame == t]]
        assert len(set(fingers.tolist()) - {-1}) >= 3
    # No contact during the first part of the approach; the hand never goes through the table.
    assert demo.contact_frame.min() > 0.15 * demo.num_frames
    assert demo.hand_vertices[..., 2].min() > -1e-3
    # No deep hand–object penetration on any frame (closing stops at 1.5 mm).
    obj = task_spec(name).obj
    for t in range(0, demo.num_frames, 6):
        pose = demo.object_pose[t]
        rot = Rotation.from_quat([pose[4], pose[5], pose[6], pose[3]]).as_matrix()
        assert obj.sdf((demo.hand_vertices[t] - pose[:3]) @ rot).min() > -2.5e-3
